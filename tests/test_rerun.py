"""`beliefsim export RECORD --rrd FILE`: a run in the Rerun viewer's format, read back
with Rerun's own reader (rerun.chunk.RrdReader): the entities, every step on both
timelines, the NEES column equal to the record's, each ellipse the 95% contour of its
covariance, SLAM's map per report; files it did not write are refused."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_refused, preset_run

pytest.importorskip("rerun")

from rerun.chunk import RrdReader

from beliefsim.record.writer import write_run


def _read(path: Path) -> dict[str, list]:  # type: ignore[type-arg]
    """Each entity's record batches, as Rerun reads the file."""
    out: dict[str, list] = {}  # type: ignore[type-arg]
    for chunk in RrdReader(path).stream():
        out.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return out


def _column(batches: list, name: str) -> list:  # type: ignore[type-arg]
    return [v for b in batches for v in b.column(b.schema.names.index(name)).to_pylist()]


def test_a_run_reads_back_from_rerun_with_its_numbers(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    rec = preset_run("q2b", 7)
    write_run(rec, tmp_path / "q2b")
    res = cli("export", str(tmp_path / "q2b"), "--rrd", str(tmp_path / "q2b.rrd"))
    assert res.code == 0, res.err
    got = _read(tmp_path / "q2b.rrd")
    for entity in ("/world/truth", "/world/estimate", "/world/estimate/ellipse",
                   "/world/landmarks", "/metrics/nees", "/metrics/nis/sensor_0",
                   "/metrics/nees_band/upper", "/world/truth/path"):  # fmt: skip
        assert entity in got, sorted(got)
    ends = rec.step_end()
    steps = _column(got["/world/estimate"], "step")
    assert steps == rec.k[ends].tolist()  # every step, in order, on the step timeline
    times = _column(got["/world/estimate"], "time")
    assert len(times) == len(ends)
    nees = [v[0] for v in _column(got["/metrics/nees"], "Scalars:scalars")]
    want = rec.nees[ends][np.isfinite(rec.nees[ends])]
    np.testing.assert_array_equal(nees, want)
    est = np.array([p[0] for p in _column(got["/world/estimate"], "Points2D:positions")])
    np.testing.assert_allclose(est, rec.mean[ends][:, :2], rtol=1e-6)  # float32 in Rerun
    # an ellipse: every outline point p has (p - m)^T P^-1 (p - m) = -2 ln(0.05)
    strips = _column(got["/world/estimate/ellipse"], "LineStrips2D:strips")
    k = 500
    ok = np.flatnonzero(np.isfinite(rec.cov[ends][:, 0, 0]))
    e = ends[ok[k]]
    pts = np.array(strips[k][0], dtype=np.float64)
    d = pts - rec.mean[e][:2]
    q = np.einsum("ij,jk,ik->i", d, np.linalg.inv(rec.cov[e][:2, :2]), d)
    np.testing.assert_allclose(q, -2 * math.log(0.05), rtol=1e-4)
    landmark = _column(got["/world/landmarks"], "Points2D:positions")[0]
    np.testing.assert_allclose(landmark, [[10.0, 10.0]])
    nis = [v[0] for v in _column(got["/metrics/nis/sensor_0"], "Scalars:scalars")]
    assert len(nis) == len(rec.updates()) == 125


def test_slam_exports_its_map_per_report(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    rec = preset_run("slam", 7)
    write_run(rec, tmp_path / "slam")
    assert cli("export", str(tmp_path / "slam"), "--rrd", str(tmp_path / "s.rrd")).code == 0
    got = _read(tmp_path / "s.rrd")
    assert rec.slam is not None
    maps = _column(got["/world/map"], "Points2D:positions")
    last = np.array(maps[-1], dtype=np.float64)
    placed = rec.slam.mean[np.isfinite(rec.slam.mean[:, 0])]
    np.testing.assert_allclose(last, placed, rtol=1e-6)
    true = _column(got["/world/truth/landmarks"], "Points2D:positions")[0]
    assert len(true) == 12


def test_export_refuses_a_file_it_did_not_write_and_a_bad_name(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    write_run(preset_run("q1", 7), tmp_path / "q1")
    theirs = tmp_path / "theirs.rrd"
    theirs.write_bytes(b"not ours")
    assert_refused(cli("export", str(tmp_path / "q1"), "--rrd", str(theirs)), "--rrd",
                   "beliefsim did not write")  # fmt: skip
    assert theirs.read_bytes() == b"not ours"
    assert_refused(cli("export", str(tmp_path / "q1"), "--rrd", str(tmp_path / "x.txt")),
                   "--rrd", "ending in .rrd")  # fmt: skip
    again = tmp_path / "ours.rrd"
    assert cli("export", str(tmp_path / "q1"), "--rrd", str(again)).code == 0
    assert cli("export", str(tmp_path / "q1"), "--rrd", str(again)).code == 0  # its own


def test_without_the_extra_the_error_names_it(monkeypatch, cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import builtins

    real = builtins.__import__

    def no_rerun(name, *args, **kwargs):  # type: ignore[no-untyped-def]
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rerun)
    out = tmp_path / "x.rrd"
    assert_refused(cli("export", "nowhere", "--rrd", str(out)), "--rrd",
                   "pip install 'beliefsim[rerun]'", out)  # fmt: skip

"""The full-SLAM smoother (sim/full_slam.py: GTSAM's least squares over every pose and
landmark, started from the filter): on Plaza2 and Plaza1 with the beacons unknown
(issue 20's target: smoothed position RMSE against the GPS at most 1.1 m), on the
simulated `slam` preset better than the filter, its record read back to the same
bytes, and without GTSAM a one-line error that names the extra."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from beliefsim.record.summary import summarize
from beliefsim.scenarios import load
from beliefsim.sim import run
from conftest import docs_text

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SLAM = ["sensors[0].estimate_landmarks=true", "filter.smooth=true"]


@pytest.mark.parametrize("log", ["plaza2", "plaza1"])
def test_the_plaza_logs_smoothed(log: str) -> None:
    rec = run(load(str(EXAMPLES / log / "data"), SLAM))
    s = summarize(rec)
    sm = s["smoother"]
    assert sm["type"] == "full_slam"
    assert sm["rmse_position_m"] <= 1.1 and sm["rmse_position_m"] < s["rmse_position_m"]
    assert sm["map_rmse_m"] < s["map_rmse_m"]  # the map is better too
    # docs "The full-SLAM smoother" says these numbers
    readme = docs_text()
    row = (f"| {rec.scenario.name} | {s['rmse_position_m']:.3f} | {sm['rmse_position_m']:.3f} | "
           f"{s['map_rmse_m']:.3f} | {sm['map_rmse_m']:.3f} |")  # fmt: skip
    assert row in readme, row


def test_the_slam_preset_smoothed_reads_back(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "s"
    res = cli("run", "slam", "--set", "steps=400", "--set", "filter.smooth=true", "--seed", "3",
              "--out", str(out))  # fmt: skip
    assert res.code == 0, res.err
    assert "smoothed (full SLAM" in res.out
    names = sorted(p.name for p in out.iterdir())
    assert "smoothed.csv" in names and "smoothed_map.csv" in names
    again = tmp_path / "again"
    assert cli("run", str(out), "--out", str(again)).code == 0
    for name in names:
        assert (again / name).read_bytes() == (out / name).read_bytes(), name
    from beliefsim.record.reader import load_run
    from beliefsim.record.writer import smoothed_csv

    assert smoothed_csv(load_run(out)) == (out / "smoothed.csv").read_text()


def test_without_gtsam_one_line_names_the_extra(cli, tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setitem(sys.modules, "gtsam", None)  # import gtsam now raises ImportError
    res = cli("run", "slam", "--set", "steps=40", "--set", "filter.smooth=true",
              "--out", str(tmp_path / "o"))  # fmt: skip
    assert res.code == 2
    assert res.err.strip().splitlines() == [res.err.strip()]
    assert "filter.smooth" in res.err and "beliefsim[slam]" in res.err
    assert not (tmp_path / "o").exists()

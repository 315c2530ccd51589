"""`beliefsim sweep` / beliefsim.sweep: every cell is the `mc` batch of its settings, to
the byte; the same bytes on one worker, two, or a Dask cluster; resume; bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import beliefsim as bs
from beliefsim import sweeps

GRID = ["--grid", "filter.process_noise_scale=0.1,1,10", "--grid",
        "filter.measurement_noise_scale=1,0.1"]  # fmt: skip
ARGS = ["q1", *GRID, "--filters", "kf", "--runs", "256", "--seed", "0", "--quiet"]


def files_of(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from beliefsim.cli import main

    out = tmp_path_factory.mktemp("sweep") / "one"
    assert main(["sweep", *ARGS, "--out", str(out)]) == 0
    return out


def test_every_cell_equals_beliefsim_mc_and_the_verdicts_follow_the_scale(
    reference: Path,
    tmp_path: Path,
    cli,  # type: ignore[no-untyped-def]
) -> None:
    summary = json.loads((reference / "summary.json").read_text())
    rows = summary["rows"]
    assert len(rows) == 6 and summary["failed"] == []
    for i, r in enumerate(rows):
        q, m = r["filter.process_noise_scale"], r["filter.measurement_noise_scale"]
        out = tmp_path / f"mc{i}"
        assert cli("mc", "q1", "--runs", "256", "--seed", "0", "--quiet", "--set", "filter.type=kf",
                   "--set", f"filter.process_noise_scale={q}", "--set",
                   f"filter.measurement_noise_scale={m}", "--out", str(out)).code == 0  # fmt: skip
        cell = reference / "cells" / f"{i:03d}-kf"
        for name in ("summary.json", "results.npz", "scenario.toml"):
            assert (cell / name).read_bytes() == (out / name).read_bytes(), (i, name)
    verdict = {(r["filter.process_noise_scale"], r["filter.measurement_noise_scale"]): r["verdict"]
               for r in rows}  # fmt: skip
    assert verdict[(1, 1)] == "consistent"
    assert verdict[(0.1, 1)] == "overconfident"
    assert verdict[(10, 1)] == "pessimistic"
    csv = (reference / "sweep.csv").read_text().splitlines()
    assert csv[0].startswith(
        "filter.process_noise_scale,filter.measurement_noise_scale,filter,anees"
    )
    assert len(csv) == 7 and (reference / "anees.png").is_file()


def test_the_same_bytes_on_two_workers_and_on_a_dask_cluster(
    reference: Path, tmp_path: Path, cli
) -> None:  # type: ignore[no-untyped-def]
    distributed = pytest.importorskip("distributed")
    assert cli("sweep", *ARGS, "--workers", "2", "--out", str(tmp_path / "two")).code == 0
    assert files_of(tmp_path / "two") == files_of(reference)
    with distributed.LocalCluster(n_workers=2, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster:  # fmt: skip
        r = cli("sweep", *ARGS, "--dask", cluster.scheduler_address, "--out", str(tmp_path / "d"))
    assert r.code == 0, r.err
    assert files_of(tmp_path / "d") == files_of(reference)


def test_resume_after_an_interrupted_sweep_runs_the_rest_only(
    reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "cut"
    ran: list[int] = []
    real = sweeps._run_cell

    def counting(args):  # type: ignore[no-untyped-def]
        ran.append(1)
        if len(ran) == 4:
            raise KeyboardInterrupt  # killed while running the fourth cell
        return real(args)

    monkeypatch.setattr(sweeps, "_run_cell", counting)
    grid = {"filter.process_noise_scale": [0.1, 1, 10], "filter.measurement_noise_scale": [1, 0.1]}
    with pytest.raises(KeyboardInterrupt):
        bs.sweep("q1", grid, runs=256, seed=0, filters=["kf"], out=out)
    assert len(list((out / "cells").iterdir())) == 3
    ran.clear()
    monkeypatch.setattr(sweeps, "_run_cell", lambda a: (ran.append(1), real(a))[1])
    result = bs.sweep("q1", grid, runs=256, seed=0, filters=["kf"], out=out, resume=True)
    assert len(ran) == 3  # the remaining cells only
    assert files_of(out) == files_of(reference)
    assert result.cell(2).summary["verdict"]["verdict"] == "consistent"  # q = 1, r = 1


def test_a_failed_cell_is_reported_and_the_others_written(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    r = cli("sweep", "q2b", "--grid", "control.u_r=5.075,1e306", "--runs", "64", "--seed", "0",
            "--quiet", "--out", str(tmp_path / "s"))  # fmt: skip
    assert r.code == 1 and "failed: run 0" in r.out
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert s["failed"] == [1] and s["rows"][0]["verdict"] in ("consistent", "overconfident")
    assert (tmp_path / "s" / "cells" / "000-ekf" / "results.npz").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--grid", "filter.nonsense=1,2"], "cell 0 (filter.nonsense=1"),
        (["--grid", "filter.process_noise_scale="], "expected at least one value"),
        (["--grid", "sensors[0].every=4,0"], "cell 1 (sensors[0].every=0"),
        (["--grid", "filter.process_noise_scale=1", "--runs", "0"], "--runs: expected a positive"),
        ([], "--grid: expected at least one"),
        (["--grid", "filter.type=kf,ekf"], "expected the filters in --filters"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path: Path, cli, args: list[str], message: str) -> None:  # type: ignore[no-untyped-def]
    runs = [] if "--runs" in args else ["--runs", "16"]
    r = cli("sweep", "q1", *args, *runs, "--quiet", "--out", str(tmp_path / "o"))
    assert r.code == 2, r.err
    assert len(r.err.strip().splitlines()) == 1 and message in r.err, r.err
    assert not (tmp_path / "o").exists()


def test_the_report_renders_a_sweep(reference: Path, tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    r = cli("report", str(reference), "--out", str(tmp_path / "r.html"))
    assert r.code == 0, r.err
    md = (tmp_path / "r.md").read_text()
    assert "beliefsim sweep report: q1, 6 cells of 256 runs" in md
    assert "kf: 1 of 6 cells consistent" in md
    assert (tmp_path / "r_figures" / "anees.png").is_file()
    assert "data:image/png;base64" in (tmp_path / "r.html").read_text()


def test_sweep_csv_holds_the_same_floats_as_each_cells_summary(reference: Path) -> None:
    """Numbers written once: every float of sweep.csv is, to the bit, the value in its
    cell's summary.json it comes from (the verdict's time-averaged NEES and interval,
    mean ANIS, RMSE), and all six verdicts are the ones the scales call for."""
    import csv

    with open(reference / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    for row in rows:
        cell = json.loads((reference / row["cell"] / "summary.json").read_text())
        v = cell["verdict"]
        assert float(row["anees"]) == v["value"]
        assert [float(row["anees_lo"]), float(row["anees_hi"])] == v["ci95"]
        assert float(row["anis"]) == cell["mean_anis"]
        assert float(row["rmse_position_m"]) == cell["rmse_position_m"]
        assert row["verdict"] == v["verdict"]
    got = {(r["filter.process_noise_scale"], r["filter.measurement_noise_scale"]): r["verdict"]
           for r in rows}  # fmt: skip
    # Q or R smaller than the truth's: overconfident; Q ten times larger: pessimistic
    # (ANEES 0.80 against 2), unless R is ten times too small too: that cell stays
    # overconfident (ANEES 3.64, its interval 3.60-3.69 far above 2; measured, seed 0)
    assert got == {
        ("0.1", "1"): "overconfident", ("0.1", "0.1"): "overconfident",
        ("1", "1"): "consistent", ("1", "0.1"): "overconfident",
        ("10", "1"): "pessimistic", ("10", "0.1"): "overconfident",
    }  # fmt: skip

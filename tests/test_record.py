"""The run record contract: columns, exact floats, atomic writes, the reader, replay."""

from __future__ import annotations

import csv
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from beliefsim.errors import RecordError
from beliefsim.record import columns, load_run, write_run
from beliefsim.record.outputs import RUN, write_dir
from beliefsim.scenarios import load
from beliefsim.sim import run
from conftest import preset_run


def test_columns_follow_the_spec_order() -> None:
    assert columns(("x", "y", "theta"), ("range", "bearing")) == [
        "k", "t", "event", "u_r", "u_l",
        "true_x", "true_y", "true_theta",
        "est_x", "est_y", "est_theta",
        "P_x_x", "P_x_y", "P_x_theta", "P_y_y", "P_y_theta", "P_theta_theta",
        "z_range", "z_bearing", "nu_range", "nu_bearing", "nis", "nees",
    ]  # fmt: skip


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_steps_csv_rows_and_cells(tmp_path: Path, name: str) -> None:
    rec = preset_run(name)
    write_run(rec, tmp_path / name)
    with open(tmp_path / name / "steps.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    K = rec.scenario.steps
    assert len(rows) == 1 + K + K // 8
    assert rows[0]["event"] == "init" and rows[0]["k"] == "0"
    assert rows[0]["u_r"] == "" and rows[0]["nis"] == ""
    mname = rec.measurement_names[0]
    for prev, row in itertools.pairwise(rows):
        if row["event"] == "update":
            assert prev["event"] == "predict" and prev["k"] == row["k"]
            assert int(row["k"]) % 8 == 0
            assert row["u_r"] == "" and row["u_l"] == ""
            assert row[f"z_{mname}"] != "" and row["nis"] != ""
        else:
            assert row["event"] == "predict"
            assert row[f"z_{mname}"] == "" and row[f"nu_{mname}"] == "" and row["nis"] == ""
            assert row["u_r"] != ""
    # floats are exact doubles: every cell reads back to the array value
    back = load_run(tmp_path / name)
    for field in ("truth", "mean", "cov", "z", "nu", "nis", "nees", "u"):
        np.testing.assert_array_equal(getattr(back, field), getattr(rec, field), err_msg=field)
    np.testing.assert_array_equal(back.k, rec.k)
    np.testing.assert_array_equal(back.event, rec.event)
    np.testing.assert_array_equal(back.sensor, rec.sensor)
    assert "nan" not in (tmp_path / name / "steps.csv").read_text().lower()


def test_summary_holds_the_contract_fields(tmp_path: Path) -> None:
    rec = preset_run("q2b")
    write_run(rec, tmp_path / "r")
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    for key in ("scenario", "seed", "filter", "steps", "updates", "rmse_position_m",
                "rmse_heading_rad", "mean_nees", "mean_nis", "covariance_change",
                "skipped_updates", "version"):  # fmt: skip
        assert key in s, key
    assert s["scenario"] == "q2b" and s["filter"] == "ekf" and s["steps"] == 1006
    assert s["updates"] == 125
    # recompute from the record's arrays: RMSE of position over the end of each step
    ends = rec.step_end()[1:]
    e = rec.truth[ends, :2] - rec.mean[ends, :2]
    assert math.isclose(s["rmse_position_m"], math.sqrt(np.mean(np.sum(e**2, axis=1))))
    ups = rec.updates()
    assert math.isclose(s["mean_nis"], float(np.mean(rec.nis[ups])))
    cc = s["covariance_change"]
    last = ups[-1]
    assert math.isclose(cc["trace_before"]["last"], float(np.trace(rec.cov[last - 1])))
    assert math.isclose(cc["trace_after"]["last"], float(np.trace(rec.cov[last])))
    assert cc["area_after_m2"]["mean"] < cc["area_before_m2"]["mean"]
    det = np.linalg.det(rec.cov[last, :2, :2])
    assert math.isclose(cc["area_after_m2"]["last"], math.pi * 5.991464547107979 * math.sqrt(det))


def test_same_seed_same_bytes_other_seed_different(tmp_path: Path) -> None:
    for name in ("a", "b"):
        write_run(run(load("q2b", seed=21)), tmp_path / name)
    write_run(run(load("q2b", seed=22)), tmp_path / "c")
    for f in ("scenario.toml", "steps.csv", "summary.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    assert (tmp_path / "a" / "steps.csv").read_bytes() != (
        tmp_path / "c" / "steps.csv"
    ).read_bytes()


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_replay_from_scenario_toml_is_byte_identical(tmp_path: Path, name: str) -> None:
    write_run(run(load(name, ["filter.process_noise_scale=2.5"], seed=5)), tmp_path / "a")
    again = load(str(tmp_path / "a" / "scenario.toml"))
    write_run(run(again), tmp_path / "b")
    for f in ("scenario.toml", "steps.csv", "summary.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f


def test_truth_is_identical_whatever_the_filter(tmp_path: Path) -> None:
    a = run(load("q1", seed=8))
    b = run(load("q1", ["filter.type=ekf", "filter.measurement_noise_scale=9"], seed=8))
    np.testing.assert_array_equal(a.truth, b.truth)
    np.testing.assert_array_equal(a.z, b.z)
    assert not np.array_equal(a.mean, b.mean)


def test_write_is_atomic_and_refuses_foreign_directories(tmp_path: Path) -> None:
    rec = preset_run("q1")
    out = tmp_path / "rec"
    write_run(rec, out)
    write_run(rec, out)  # an existing record is replaced
    assert sorted(p.name for p in out.iterdir()) == ["scenario.toml", "steps.csv", "summary.json"]
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(RecordError, match="expected a new directory or a run record"):
        write_run(rec, foreign)
    assert (foreign / "thesis.tex").read_text() == "precious"
    # nothing but the finished directories is left in the parent (no temporaries)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "rec"]


def test_interrupted_write_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    import os

    calls = []
    real = os.fsync

    def fsync(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 2:  # Ctrl-C while the second file is being written
            raise KeyboardInterrupt
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    with pytest.raises(KeyboardInterrupt):
        write_dir(tmp_path / "x", {"steps.csv": "fine", "summary.json": "never"}, RUN)
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output_is_a_record_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(RecordError, match="cannot write"):
        write_run(preset_run("q1"), tmp_path / "file" / "sub")


@pytest.fixture
def q1_dir(tmp_path: Path) -> Path:
    write_run(preset_run("q1"), tmp_path / "q1")
    return tmp_path / "q1"


def test_reader_rejects_a_missing_file(q1_dir: Path) -> None:
    (q1_dir / "summary.json").unlink()
    with pytest.raises(RecordError, match=r"missing summary\.json"):
        load_run(q1_dir)


def test_reader_rejects_a_renamed_column(q1_dir: Path) -> None:
    p = q1_dir / "steps.csv"
    p.write_text(p.read_text().replace("est_x", "est_X", 1))
    with pytest.raises(RecordError, match="column 8: expected 'est_x', got 'est_X'"):
        load_run(q1_dir)


def test_reader_rejects_a_truncated_file(q1_dir: Path) -> None:
    p = q1_dir / "steps.csv"
    text = p.read_text()
    p.write_text(text[: len(text) // 2])
    with pytest.raises(RecordError, match="truncated"):
        load_run(q1_dir)


def test_reader_rejects_a_bad_cell(q1_dir: Path) -> None:
    p = q1_dir / "steps.csv"
    lines = p.read_text().splitlines(keepends=True)
    lines[5] = lines[5].replace("predict", "predikt")
    p.write_text("".join(lines))
    with pytest.raises(RecordError, match="line 6: event: expected one of"):
        load_run(q1_dir)


def test_reader_rejects_something_that_is_not_a_record(tmp_path: Path) -> None:
    with pytest.raises(RecordError, match="no such directory"):
        load_run(tmp_path / "nope")
    with pytest.raises(RecordError, match=r"missing scenario\.toml"):
        load_run(tmp_path)


def test_a_record_of_a_model_with_one_input_reads_back(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The reader took two input columns whatever the model's (a bug until 2026-12-17):
    a linear model with one input reads back to the same arrays and bytes."""
    import numpy as np

    from beliefsim.record.reader import load_run
    from beliefsim.record.writer import steps_csv, write_run
    from beliefsim.scenarios import from_dict, read_preset
    from beliefsim.sim.runner import run

    raw = read_preset("q1")
    raw["motion"]["B"] = [[0.1], [0.0]]  # type: ignore[index]
    raw["motion"]["inputs"] = ["push"]  # type: ignore[index]
    raw["control"] = {"push": 1.0}
    rec = run(from_dict(raw))
    assert rec.u.shape[1] == 1
    write_run(rec, tmp_path / "r")
    back = load_run(tmp_path / "r")
    np.testing.assert_array_equal(back.u, rec.u)
    np.testing.assert_array_equal(back.mean, rec.mean)
    assert steps_csv(back) == (tmp_path / "r" / "steps.csv").read_text()

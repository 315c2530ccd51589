"""No command deletes or overwrites a file it did not write (record/outputs.py, decision 0011).

Every command that takes --out (or --save) is tried on a folder of a user's own
files: it refuses with one line naming what is in the way, exit 2, and every
file is as it was; rewriting an output of its own kind replaces its own files
only and keeps what plot and report put beside them.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from beliefsim.errors import RecordError
from beliefsim.record.outputs import RUN, carries_mark, write_dir, write_file


def _snapshot(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture
def thesis(tmp_path: Path) -> Path:
    """The issue's example: a user's folder that happens to hold a summary.json."""
    d = tmp_path / "thesis"
    (d / "chapters").mkdir(parents=True)
    (d / "summary.json").write_text("{}\n")
    (d / "chapters" / "intro.tex").write_text("x\n")
    (d / "data.csv").write_text("a,b\n")
    return d


def _refused(r, root: Path, before: dict[str, bytes]) -> None:
    assert r.code == 2, r.out + r.err
    assert len(r.err.strip().splitlines()) == 1, r.err
    assert "beliefsim did not write" in r.err, r.err
    assert _snapshot(root) == before


@pytest.mark.parametrize(
    "args",
    [
        ["run", "q1"],
        ["run", "q1", "--smooth"],
        ["mc", "q1", "--runs", "8", "--quiet"],
        ["mc", "q1", "--filters", "kf,ekf", "--runs", "8", "--quiet"],
        ["compare", "q1", "--filters", "kf,ekf", "--set", "steps=16"],
    ],
)
def test_an_output_directory_never_takes_a_users_folder(cli, thesis: Path, args) -> None:
    before = _snapshot(thesis)
    r = cli(*args, "--out", str(thesis))
    _refused(r, thesis, before)
    assert "chapters/" in r.err and "summary.json" in r.err
    assert sorted(p.name for p in thesis.parent.iterdir()) == ["thesis"]  # no temporaries


def test_rerunning_into_a_record_keeps_what_plot_and_report_wrote(
    cli, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    rec = tmp_path / "q1"
    assert cli("run", "q1", "--smooth", "--set", "steps=40", "--out", str(rec)).code == 0
    assert cli("plot", str(rec)).code == 0
    assert cli("report", str(rec), "--out", str(rec / "report.html")).code == 0
    (rec / "notes.txt").write_text("mine\n")
    kept = {n: b for n, b in _snapshot(rec).items() if n.split("/")[0] not in RUN.own}
    r = cli("run", "q1", "--seed", "3", "--set", "steps=40", "--out", str(rec))
    assert r.code == 0, r.err
    after = _snapshot(rec)
    assert {n: b for n, b in after.items() if n in kept} == kept  # every other file as it was
    assert "smoothed.csv" not in after  # the old record's own file that the new one lacks
    assert json.loads(after["summary.json"])["seed"] == 3
    assert "kept figures/" in caplog.text and "notes.txt" in caplog.text  # and says so
    assert not [p for p in rec.iterdir() if p.name.startswith(".")]


def test_a_record_of_another_kind_is_refused_by_name(cli, tmp_path: Path) -> None:
    rec, mc = tmp_path / "rec", tmp_path / "mc"
    assert cli("run", "q1", "--set", "steps=16", "--out", str(rec)).code == 0
    assert (
        cli("mc", "q1", "--runs", "8", "--set", "steps=16", "--quiet", "--out", str(mc)).code == 0
    )
    before = _snapshot(tmp_path)
    r = cli("mc", "q1", "--runs", "8", "--quiet", "--out", str(rec))
    assert r.code == 2 and "got a run record" in r.err, r.err
    r = cli("run", "q1", "--out", str(mc))
    assert r.code == 2 and "got a Monte Carlo record" in r.err, r.err
    assert _snapshot(tmp_path) == before


def test_a_monte_carlo_record_is_rewritten_in_place(cli, tmp_path: Path) -> None:
    mc = tmp_path / "mc"
    args = ("mc", "q1", "--set", "steps=16", "--quiet", "--out", str(mc))
    assert cli(*args, "--runs", "8").code == 0
    assert cli("report", str(mc), "--out", str(mc / "report.html")).code == 0
    report = (mc / "report.html").read_bytes()
    assert cli(*args, "--runs", "9").code == 0
    assert json.loads((mc / "summary.json").read_text())["runs"] == 9
    assert (mc / "report.html").read_bytes() == report


def test_plot_refuses_to_overwrite_a_users_figure_and_writes_nothing(cli, tmp_path: Path) -> None:
    rec, figs = tmp_path / "rec", tmp_path / "figs"
    assert cli("run", "q1", "--set", "steps=16", "--out", str(rec)).code == 0
    figs.mkdir()
    (figs / "trajectory.png").write_bytes(b"my own figure")
    before = _snapshot(figs)
    _refused(cli("plot", str(rec), "--out", str(figs)), figs, before)
    (figs / "trajectory.png").unlink()
    assert cli("plot", str(rec), "--out", str(figs)).code == 0
    assert cli("plot", str(rec), "--out", str(figs)).code == 0  # its own figures: replaced
    for fmt in ("svg", "pdf"):
        assert cli("plot", str(rec), "--out", str(figs), "--format", fmt).code == 0
    assert all(carries_mark(p) for p in figs.iterdir())


@pytest.mark.parametrize("victim", ["cmp.html", "cmp.md", "cmp_figures/trajectory.png"])
def test_report_refuses_to_overwrite_a_users_file(cli, tmp_path: Path, victim: str) -> None:
    rec = tmp_path / "rec"
    assert cli("run", "q1", "--set", "steps=16", "--out", str(rec)).code == 0
    out = tmp_path / "cmp.html"
    assert cli("report", str(rec), "--out", str(out)).code == 0
    assert cli("report", str(rec), "--out", str(out)).code == 0  # its own: replaced
    written = _snapshot(tmp_path)
    assert victim in written, sorted(written)
    (tmp_path / victim).write_text("my own\n")
    before = _snapshot(tmp_path)
    _refused(cli("report", str(rec), "--out", str(out)), tmp_path, before)


@pytest.mark.parametrize("ext", [".gif", ".png"])
def test_animate_save_refuses_to_overwrite_a_users_file(cli, tmp_path: Path, ext: str) -> None:
    rec = tmp_path / "rec"
    assert cli("run", "q1", "--set", "steps=16", "--out", str(rec)).code == 0
    save = tmp_path / f"movie{ext}"
    args = ("animate", str(rec), "--save", str(save), "--quiet", "--size", "320x240")
    assert cli(*args).code == 0
    assert carries_mark(save)
    assert cli(*args).code == 0  # its own export: replaced
    save.write_bytes(b"my own")
    before = _snapshot(tmp_path)
    _refused(cli(*args), tmp_path, before)


def test_animate_save_mp4_carries_the_mark(cli, tmp_path: Path) -> None:
    pytest.importorskip("imageio_ffmpeg")
    rec = tmp_path / "rec"
    assert cli("run", "q1", "--set", "steps=16", "--out", str(rec)).code == 0
    save = tmp_path / "m.mp4"
    args = ("animate", str(rec), "--save", str(save), "--quiet", "--size", "320x240")
    assert cli(*args).code == 0 and carries_mark(save)
    assert cli(*args).code == 0


def test_compare_rewrites_its_own_output_and_keeps_a_report(cli, tmp_path: Path) -> None:
    root = tmp_path / "cmp"
    args = ("compare", "q1", "--filters", "kf,ekf", "--set", "steps=16", "--out", str(root))
    assert cli(*args).code == 0
    assert cli("report", str(root / "kf"), "--out", str(root / "report.html")).code == 0
    report = (root / "report.html").read_bytes()
    assert cli(*args).code == 0
    assert (root / "report.html").read_bytes() == report
    (root / "compare.md").write_text("my own table\n")  # a user's file under our name...
    (root / "compare.json").write_text('{"mine": 1}\n')  # ...and the index no longer ours
    before = _snapshot(root)
    _refused(cli(*args), root, before)


def test_mc_filters_rewrites_its_own_output(cli, tmp_path: Path) -> None:
    root = tmp_path / "mcf"
    args = ("mc", "q1", "--filters", "kf,ekf", "--runs", "8", "--set", "steps=16", "--quiet")
    assert cli(*args, "--out", str(root)).code == 0
    table = json.loads((root / "compare.json").read_text())
    assert list(table["filters"]) == ["kf", "ekf"] and table["runs"] == 8
    assert cli(*args, "--out", str(root)).code == 0


def test_drive_refuses_a_users_folder_before_opening_a_window(cli, thesis: Path) -> None:
    pytest.importorskip("pygame")
    before = _snapshot(thesis)
    _refused(cli("drive", "q2a", "--keys", "escape", "--out", str(thesis)), thesis, before)


def test_a_refused_write_into_an_empty_directory_leaves_it_empty(tmp_path: Path) -> None:
    out = tmp_path / "empty"
    out.mkdir()
    with pytest.raises(ValueError, match="does not own"):
        write_dir(out, {"steps.csv": "a", "thesis.tex": "b"}, RUN)
    assert list(out.iterdir()) == []
    write_dir(out, {"steps.csv": "a\n", "summary.json": "{}\n"}, RUN)  # empty: accepted
    assert sorted(p.name for p in out.iterdir()) == ["steps.csv", "summary.json"]


def test_a_single_file_is_replaced_only_when_it_carries_the_mark(tmp_path: Path) -> None:
    p = tmp_path / "t.md"
    write_file(p, b"# a table\n\nwritten by beliefsim 0\n")
    write_file(p, b"# a table\n\nwritten by beliefsim 0, again\n")
    p.write_text("my notes\n")
    with pytest.raises(RecordError, match="beliefsim did not write"):
        write_file(p, b"written by beliefsim\n")
    assert p.read_text() == "my notes\n"
    with pytest.raises(RecordError, match="got a directory"):
        write_file(tmp_path, b"x")

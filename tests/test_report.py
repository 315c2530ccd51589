"""Figures and reports: real PNG/SVG files, and report tables that hold their record's numbers."""

from __future__ import annotations

import csv
import io
import json
import math
from html.parser import HTMLParser
from pathlib import Path

import pytest
from PIL import Image

from beliefsim.analysis.riccati import lifted_steady_state


class Tables(HTMLParser):
    """{table id: rows of cells}, a cell's exact value taken from data-value when present."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[object]]] = {}
        self._id: str | None = None
        self._row: list[object] | None = None
        self._cell: list[str] | None = None
        self._value: str | None = None
        self.images = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "table":
            self._id = a.get("id")
            self.tables[self._id or ""] = []
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
            self._value = a.get("data-value")
        elif tag == "img" and (a.get("src") or "").startswith("data:image/png;base64,"):
            self.images += 1

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._row is not None and self._cell is not None:
            text = "".join(self._cell)
            self._row.append(float(self._value) if self._value is not None else text)
            self._cell = None
        elif tag == "tr" and self._row is not None and self._id is not None:
            self.tables[self._id].append(self._row)
            self._row = None


def parse(path: Path) -> Tables:
    p = Tables()
    p.feed(path.read_text("utf-8"))
    return p


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from beliefsim.cli import main

    root = tmp_path_factory.mktemp("records")
    out = {}
    for name, args in (
        ("q1", ["run", "q1", "--seed", "3"]),
        ("q2b", ["run", "q2b", "--seed", "3"]),
        ("q2b-mis", ["run", "q2b", "--seed", "3", "--set", "filter.process_noise_scale=4"]),
    ):
        assert main([*args, "--out", str(root / name)]) == 0
        out[name] = root / name
    return out


def test_plot_writes_real_figures(cli, records: dict[str, Path], tmp_path: Path) -> None:
    r = cli("plot", str(records["q2b"]), str(records["q2b-mis"]), "--out", str(tmp_path / "f"))
    assert r.code == 0, r.err
    names = sorted(p.name for p in (tmp_path / "f").iterdir())
    assert names == sorted(
        f"{n}.png"
        for n in ("trajectory", "prior", "covariance", "errors", "uncertainty", "consistency")
    )
    for p in (tmp_path / "f").iterdir():
        with Image.open(p) as im:
            assert im.format == "PNG" and im.size[0] >= 600
            # not a blank canvas: a figure has many colours
            assert len(im.convert("RGB").getcolors(maxcolors=1 << 20) or []) > 50
    r = cli("plot", str(records["q1"]), "--out", str(tmp_path / "s"), "--format", "svg")
    assert r.code == 0 and (tmp_path / "s" / "trajectory.svg").read_text().lstrip().startswith(
        "<?xml"
    )


def test_plot_refuses_records_with_different_truths(
    cli, records: dict[str, Path], tmp_path: Path
) -> None:
    r = cli("plot", str(records["q1"]), str(records["q2b"]), "--out", str(tmp_path / "f"))
    assert r.code == 2 and r.err.count("\n") == 1 and "same truth" in r.err
    assert not (tmp_path / "f").exists()


def _steps(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO((path / "steps.csv").read_text())))


def test_report_tables_hold_the_record_numbers(
    cli, records: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "r" / "q1.html"
    r = cli("report", str(records["q1"]), "--out", str(out))
    assert r.code == 0, r.err
    assert (
        out.with_suffix(".md").is_file()
        and (tmp_path / "r" / "q1_figures" / "trajectory.png").is_file()
    )
    doc = parse(out)
    assert doc.images >= 7  # the six figures and the update figure, embedded
    summary = json.loads((records["q1"] / "summary.json").read_text())
    rows = {row[0]: row[1] for row in doc.tables["summary"][1:]}
    assert rows["RMSE position (m)"] == summary["rmse_position_m"]
    assert rows["mean NEES"] == summary["mean_nees"]
    assert rows["mean NIS"] == summary["mean_nis"]
    # every update row against steps.csv, recomputed here
    steps = _steps(records["q1"])
    ups = [(i, row) for i, row in enumerate(steps) if row["event"] == "update"]
    table = doc.tables["updates-0"]
    header = table[0]
    assert len(table) - 1 == len(ups) == 100
    col = {h: c for c, h in enumerate(header)}
    for (i, row), cells in zip(ups, table[1:], strict=True):
        prior = steps[i - 1]
        assert cells[col["k"]] == float(row["k"])
        assert cells[col["NIS"]] == pytest.approx(float(row["nis"]), rel=1e-15)
        assert cells[col["ν_x"]] == float(row["nu_x"])
        tr_b = float(prior["P_x_x"]) + float(prior["P_y_y"])
        tr_a = float(row["P_x_x"]) + float(row["P_y_y"])
        assert cells[col["trace before"]] == pytest.approx(tr_b, rel=1e-14)
        assert cells[col["trace after"]] == pytest.approx(tr_a, rel=1e-14)
        det_b = float(prior["P_x_x"]) * float(prior["P_y_y"]) - float(prior["P_x_y"]) ** 2
        assert cells[col["area before (m²)"]] == pytest.approx(
            math.pi * 5.991464547107979 * math.sqrt(det_b), rel=1e-12
        )
        assert 0 < cells[col["area −%"]] < 100
    # the steady state beside the Riccati solution of the lifted system
    from beliefsim.record.reader import load_run

    prior_ss, post_ss = lifted_steady_state(load_run(records["q1"]).scenario)
    ss = {row[0]: row[1:] for row in doc.tables["steady-state"][1:]}
    assert ss["P_x_x"][1] == pytest.approx(prior_ss[0, 0], rel=1e-12)
    assert ss["P_y_y"][3] == pytest.approx(post_ss[1, 1], rel=1e-12)
    assert ss["P_x_x"][0] == pytest.approx(ss["P_x_x"][1], abs=1e-9)
    verdict = doc.tables["verdict"][1]
    assert verdict[-1] in ("consistent", "overconfident", "pessimistic")
    assert verdict[3] < 2 < verdict[4]  # the chi-square band of the mean NIS holds m = 2


def test_report_of_several_records_side_by_side(
    cli, records: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "cmp.html"
    r = cli("report", str(records["q2b"]), str(records["q2b-mis"]), "--out", str(out))
    assert r.code == 0, r.err
    doc = parse(out)
    head = doc.tables["summary"][0]
    assert len(head) == 3 and "Q x4" in head[2]
    for k, name in ((1, "q2b"), (2, "q2b-mis")):
        s = json.loads((records[name] / "summary.json").read_text())
        rows = {row[0]: row[k] for row in doc.tables["summary"][1:]}
        assert rows["RMSE heading (rad)"] == s["rmse_heading_rad"]
    assert "updates-0" in doc.tables and "updates-1" in doc.tables


def test_report_of_a_monte_carlo_record(cli, tmp_path: Path) -> None:
    mc = tmp_path / "mc"
    assert cli("mc", "q1", "--runs", "200", "--out", str(mc), "--quiet").code == 0
    r = cli("report", str(mc), "--out", str(mc / "report.html"))
    assert r.code == 0, r.err
    doc = parse(mc / "report.html")
    s = json.loads((mc / "summary.json").read_text())
    rows = {row[0]: row[1] for row in doc.tables["mc"][1:]}
    assert rows["runs"] == 200 and rows["mean ANEES over steps"] == s["mean_anees"]
    assert doc.tables["verdict"][1][-1] == s["verdict"]["verdict"]


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


@pytest.mark.parametrize(
    "damage", ["not-a-record", "missing-column", "renamed-column", "truncated"]
)
def test_report_rejects_bad_records(
    cli, records: dict[str, Path], tmp_path: Path, damage: str
) -> None:
    bad = _copy(records["q1"], tmp_path / "bad")
    text = (bad / "steps.csv").read_text()
    lines = text.splitlines(keepends=True)
    if damage == "not-a-record":
        (bad / "steps.csv").unlink()
    elif damage == "missing-column":
        (bad / "steps.csv").write_text("".join(",".join(ln.split(",")[:-1]) + "\n" for ln in lines))
    elif damage == "renamed-column":
        (bad / "steps.csv").write_text(lines[0].replace("nees", "neez") + "".join(lines[1:]))
    else:
        (bad / "steps.csv").write_text(
            "".join(lines[: len(lines) // 2]) + lines[len(lines) // 2][:7]
        )
    out = tmp_path / "rep.html"
    r = cli("report", str(bad), "--out", str(out))
    assert r.code == 2 and r.err.count("\n") == 1, r.err
    assert str(bad) in r.err or "steps.csv" in r.err
    assert not out.exists() and not (tmp_path / "rep_figures").exists()


def test_report_rejects_a_directory_that_is_no_record(cli, tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    r = cli("report", str(tmp_path / "empty"), "--out", str(tmp_path / "x.html"))
    assert r.code == 2 and "not a run record" in r.err
    r = cli("report", str(tmp_path / "nope"), "--out", str(tmp_path / "x.html"))
    assert r.code == 2 and "no such directory" in r.err
    assert not (tmp_path / "x.html").exists()


def test_a_one_run_report_judges_the_state_by_a_monte_carlo_batch(cli, tmp_path: Path) -> None:
    """q2b's one run has a mean NEES near 10 and innovations inside their band: the headline
    must not say "consistent" from the NIS; it says what a batch of the scenario shows."""
    rec = tmp_path / "q2b"
    assert cli("run", "q2b", "--seed", "7", "--out", str(rec)).code == 0
    out = tmp_path / "r.html"
    r = cli("report", str(rec), "--out", str(out))
    assert r.code == 0, r.err
    assert "1000 runs" in r.err  # the batch shows its progress
    doc = parse(out)
    state = doc.tables["state-verdict"][1]
    assert state[-1] == "overconfident" and state[-2] == 1000
    # the same numbers as the command the report names
    mc = tmp_path / "mc"
    args = ("mc", str(rec / "scenario.toml"), "--runs", "1000", "--seed", "7", "--quiet")
    assert cli(*args, "--engine", "numpy", "--out", str(mc)).code == 0
    v = json.loads((mc / "summary.json").read_text())["verdict"]
    assert state[1] == pytest.approx(v["value"], rel=1e-12)
    assert [state[3], state[4]] == pytest.approx(v["ci95"], rel=1e-12)
    text = out.read_text("utf-8")
    assert "<strong>overconfident</strong>" in text and "<strong>consistent</strong>" not in text
    assert doc.tables["verdict"][1][-1] == "consistent"  # the NIS, named for what it tests
    assert "innovations look consistent" in text


def test_report_tables_do_not_wrap_or_hide_in_a_small_box(cli, records, tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    assert cli("report", str(records["q1"]), "--out", str(out), "--quiet").code == 0
    css = out.read_text("utf-8").split("<style>")[1].split("</style>")[0]
    assert "white-space:nowrap" in css  # a gain cell stays on one line
    assert ".scroll{max-height:75vh" in css and "position:sticky" in css  # most of a screen


def test_a_run_without_updates_gets_no_empty_update_figure(cli, tmp_path: Path) -> None:
    """Dead reckoning (no measurement in the run) once got an empty updates-0.png and an
    empty table; the section now says so in one line and draws nothing."""
    rec = tmp_path / "dr"
    args = ("run", "q2b", "--set", "steps=30", "--set", "sensors[0].every=100", "--out", str(rec))
    assert cli(*args).code == 0
    out = tmp_path / "r.html"
    r = cli("report", str(rec), "--out", str(out))
    assert r.code == 0, r.err
    doc = parse(out)
    assert "updates-0" not in doc.tables
    assert not (tmp_path / "r_figures" / "updates-0.png").exists()
    assert "No measurement updated this run" in out.read_text(encoding="utf-8")


def test_a_slam_reports_update_table_has_no_column_of_nan_gains(cli, tmp_path: Path) -> None:
    """slam's report read "gain K [nan nan; ...]" in every row: the gain spans the map,
    which the record does not keep. The column goes and the table says why; a run of a
    known map keeps it."""
    rec = tmp_path / "s"
    assert cli("run", "slam", "--set", "steps=120", "--out", str(rec)).code == 0
    out = tmp_path / "r.html"
    assert cli("report", str(rec), "--out", str(out)).code == 0
    text = out.read_text(encoding="utf-8")
    assert "nan nan" not in text and "gain K" not in text.replace(
        "the gain K spans the map in SLAM and is not recorded", ""
    )
    assert "the gain K spans the map in SLAM and is not recorded" in text
    assert cli("run", "q2b", "--set", "steps=40", "--out", str(tmp_path / "q")).code == 0
    assert cli("report", str(tmp_path / "q"), "--out", str(tmp_path / "q.html")).code == 0
    assert "gain K" in (tmp_path / "q.html").read_text(encoding="utf-8")

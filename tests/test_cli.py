"""The command line: success paths, and every kind of bad input -> exit 2, one line, no output."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest


def preset_text(name: str) -> str:
    return (resources.files("beliefsim.scenarios") / "presets" / f"{name}.toml").read_text()


def test_presets_lists_one_line_each(cli) -> None:
    r = cli("presets")
    assert r.code == 0
    lines = r.out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == ["q1", "q2a", "q2b", "slam", "slam-clutter"]


def test_run_writes_a_record_and_reports(cli, tmp_path: Path) -> None:
    r = cli("run", "q1", "--seed", "7", "--out", str(tmp_path / "q1"))
    assert r.code == 0, r.err
    assert "q1 seed 7 kf" in r.out and "mean NEES" in r.out
    s = json.loads((tmp_path / "q1" / "summary.json").read_text())
    assert s["seed"] == 7
    r2 = cli("run", str(tmp_path / "q1" / "scenario.toml"), "--out", str(tmp_path / "again"))
    assert r2.code == 0, r2.err
    for f in ("steps.csv", "scenario.toml", "summary.json"):
        assert (tmp_path / "q1" / f).read_bytes() == (tmp_path / "again" / f).read_bytes()


def test_set_overrides_reach_the_filter(cli, tmp_path: Path) -> None:
    r = cli("run", "q2b", "--set", "filter.process_noise_scale=4", "--out", str(tmp_path / "m"))
    assert r.code == 0, r.err
    text = (tmp_path / "m" / "scenario.toml").read_text()
    assert "process_noise_scale = 4.0" in text or "process_noise_scale = 4" in text
    base = cli("run", "q2b", "--out", str(tmp_path / "b"))
    assert base.code == 0
    a = (tmp_path / "m" / "steps.csv").read_text().splitlines()[2].split(",")
    b = (tmp_path / "b" / "steps.csv").read_text().splitlines()[2].split(",")
    assert a[:11] == b[:11]  # same truth and same first prediction mean
    assert a[11] != b[11]  # but a 4x process covariance
    assert float(a[11]) == pytest.approx(4 * float(b[11]), rel=1e-12)


def test_validate_and_help(cli, tmp_path: Path) -> None:
    p = tmp_path / "mine.toml"
    p.write_text(preset_text("q2b"))
    r = cli("validate", str(p))
    assert r.code == 0 and "range_bearing every 8" in r.out
    h = cli("run", "--help")
    assert h.code == 0 and "examples:" in h.out and "--set" in h.out
    top = cli("--help")
    assert top.code == 0 and "presets" in top.out


def test_python_dash_m_and_console_script(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "beliefsim", "presets"], capture_output=True, text=True, check=False
    )
    assert r.returncode == 0 and "q2b" in r.stdout
    exe = Path(sys.executable).parent / "beliefsim"
    if exe.exists():
        r = subprocess.run([str(exe), "run", "nope"], capture_output=True, text=True, check=False)
        assert r.returncode == 2
        assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


# (preset, substitution old -> new, expected message fragment)
BAD_FILES = [
    (
        "q1",
        ('type = "linear"\nA', 'type = "linear"\ncolour = "red"\nA'),
        "motion.colour: unknown key",
    ),
    ("q1", ("steps = 800", "# no steps"), "steps: missing required key"),
    ("q1", ("steps = 800", 'steps = "ten"'), "steps: expected a positive integer, got 'ten'"),
    ("q1", ("steps = 800", "steps = 0"), "steps: expected a positive integer, got 0"),
    ("q1", ("steps = 800", "steps = -3"), "steps: expected a positive integer, got -3"),
    ("q1", ("dt = 0.125", "dt = 0.0"), "dt: expected a positive number, got 0.0"),
    ("q1", ("dt = 0.125", "dt = -1"), "dt: expected a positive number, got -1"),
    ("q1", ("dt = 0.125", "dt = nan"), "dt: expected a finite number, got nan"),
    ("q1", ("u_r = 0.1", "u_r = inf"), "control.u_r: expected a finite number, got inf"),
    (
        "q1",
        ("C = [[1.0, 0.0], [0.0, 2.0]]", "C = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]"),
        "sensors[0].C: expected a mx2 matrix, got row 0 with 3 entries",
    ),
    (
        "q1",
        ("A = [[1.0, 0.0], [0.0, 1.0]]", "A = [[1.0, nan], [0.0, 1.0]]"),
        "motion.A[0][1]: expected a finite number, got nan",
    ),
    (
        "q1",
        ("noise_cov = [[0.1, 0.0], [0.0, 0.15]]", "noise_cov = [[0.1, 0.05], [0.0, 0.15]]"),
        "motion.noise_cov: expected a symmetric covariance matrix",
    ),
    (
        "q1",
        ("noise_cov = [[0.1, 0.0], [0.0, 0.15]]", "noise_cov = [[0.1, 0.5], [0.5, 0.15]]"),
        "motion.noise_cov: expected a positive semidefinite covariance",
    ),
    (
        "q1",
        ("noise_cov = [[0.05, 0.0], [0.0, 0.075]]", "noise_cov = [[-0.05, 0.0], [0.0, 0.075]]"),
        "sensors[0].noise_cov[0][0]: expected a non-negative variance, got -0.05",
    ),
    (
        "q1",
        ("noise_cov = [[0.1, 0.0], [0.0, 0.15]]", "noise_cov = [[0.1, 0.0, 0.0]]"),
        "motion.noise_cov: expected a 2x2 matrix, got 1 rows",
    ),
    ("q1", ("every = 8", "every = 0"), "sensors[0].every: expected a positive integer, got 0"),
    ("q1", ("every = 8", "every = 2.5"), "sensors[0].every: expected a positive integer, got 2.5"),
    (
        "q2b",
        ("landmark = [10.0, 10.0]", "landmark = [10.0]"),
        "sensors[0].landmark: expected a list of 2 numbers, got [10.0]",
    ),
    (
        "q2b",
        ("landmark = [10.0, 10.0]", 'landmark = "north"'),
        "sensors[0].landmark: expected a list of 2 numbers, got 'north'",
    ),
    (
        "q2b",
        ("landmark = [10.0, 10.0]", 'landmark = [10.0, "x"]'),
        "sensors[0].landmark[1]: expected a number, got 'x'",
    ),
    ("q2b", ('type = "ekf"', 'type = "kf"'), "filter.type: expected a filter for nonlinear models"),
    (
        "q2b",
        ('type = "ekf"', 'type = "magic"'),
        "filter.type: expected one of ekf, kf, pf, ukf, got 'magic'",
    ),
    (
        "q1",
        ("state = [0.0, 0.0]", "state = [0.0, 0.0, 0.0]"),
        "initial.state: expected a list of 2 numbers",
    ),
    ("q1", ("steps = 800", "steps = 800\nsteps = 3"), "expected a TOML file, got a syntax error"),
    ("q1", ("[control]", "[control"), "expected a TOML file, got a syntax error"),
]


@pytest.mark.parametrize(("preset", "sub", "message"), BAD_FILES)
def test_bad_scenario_file_exit_2_one_line(cli, tmp_path: Path, preset, sub, message) -> None:
    text = preset_text(preset)
    old, new = sub
    assert old in text
    p = tmp_path / "my.toml"
    p.write_text(text.replace(old, new, 1))
    out = tmp_path / "out"
    for cmd in (["run", str(p), "--out", str(out)], ["validate", str(p)]):
        r = cli(*cmd)
        assert r.code == 2, (cmd, r.out, r.err)
        assert r.err.count("\n") == 1, r.err
        assert r.err.startswith(f"{p}: "), r.err
        assert message in r.err, r.err
        assert "Traceback" not in r.err
    assert not out.exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["my.toml"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "q9"], "unknown preset 'q9': expected one of q1, q2a, q2b"),
        (["run", "missing.toml"], "missing.toml: cannot read the scenario file"),
        (
            ["run", "q1", "--set", "sensors[3].every=4"],
            "--set sensors[3].every: expected an index below 1",
        ),
        (["run", "q1", "--set", "motion.wheels=4"], "motion.wheels: unknown key"),
        (["run", "q1", "--set", "steps"], "--set steps: expected dotted.key=value"),
        (["run", "q1", "--seed", "-1"], "seed: expected a non-negative integer, got -1"),
        (["run", "q1", "--seed", "x"], "argument --seed: invalid int value"),
        (["run", "q2b", "--filter", "kf"], "filter.type: expected a filter for nonlinear models"),
    ],
)
def test_bad_arguments_exit_2_one_line(cli, tmp_path: Path, args, message) -> None:
    out = tmp_path / "out"
    r = cli(*args, "--out", str(out))
    assert r.code == 2, r.err
    assert r.err.count("\n") == 1, r.err
    assert message in r.err, r.err
    assert not out.exists()


def test_unreadable_file_and_directory_as_scenario(cli, tmp_path: Path) -> None:
    d = tmp_path / "dir.toml"
    d.mkdir()
    r = cli("validate", str(d))
    assert r.code == 2 and "cannot read the scenario file" in r.err
    b = tmp_path / "bin.toml"
    b.write_bytes(b"\xff\xfe\x00garbage")
    r = cli("validate", str(b))
    assert r.code == 2 and "UTF-8" in r.err and r.err.count("\n") == 1


def test_unwritable_output_exit_2(cli, tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    r = cli("run", "q1", "--out", str(tmp_path / "afile" / "rec"))
    assert r.code == 2 and "cannot write there" in r.err and r.err.count("\n") == 1
    r = cli("run", "q1", "--out", str(tmp_path / "afile"))
    assert r.code == 2 and "expected a new directory or a run record, got a file" in r.err
    assert (tmp_path / "afile").read_text() == "x"


def test_landmark_variant_records_the_skip(cli, tmp_path: Path) -> None:
    out = tmp_path / "onM"
    r = cli(
        "run", "q2b", "--set", "initial.state=[10.0, 10.0, 0.0]", "--set", "control.u_r=0.0",
        "--set", "control.u_l=0.0", "--set", "steps=80", "--out", str(out),
    )  # fmt: skip
    assert r.code == 0, r.err
    s = json.loads((out / "summary.json").read_text())
    assert s["updates_skipped"] == 10 and len(s["skipped_updates"]) == 10
    assert "landmark" in s["skipped_updates"][0]["reason"]
    text = (out / "steps.csv").read_text().lower()
    assert "nan" not in text and "inf" not in text
    assert "skipped" in r.out


def test_debug_shows_the_traceback(cli) -> None:
    from beliefsim.errors import ScenarioError

    with pytest.raises(ScenarioError):
        cli("--debug", "run", "q9")


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "q1", "--seed", "3", "--set", "steps=5", "--smooth"],
        ["--debug", "mc", "q2b", "--runs", "10", "--workers", "2", "--engine", "numpy"],
        ["validate", "q2a", "--set", "steps=9"],
        ["presets"],
    ],
)
def test_building_only_the_named_commands_parser_parses_the_same(argv: list[str]) -> None:
    # start-up builds only the parser of the command given; it must read argv alike
    from beliefsim.cli.parser import _build_parser, _command_in

    assert _command_in(argv) == next(a for a in argv if not a.startswith("-"))
    assert vars(_build_parser(only=_command_in(argv)).parse_args(argv)) == vars(
        _build_parser().parse_args(argv)
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "q2b", "--set", "motion.wheel_radius=1e160"], "step 2: the estimate's covariance"),
        (["run", "q2b", "--set", "dt=1e300"], "step 1: the estimate's covariance"),
        (["run", "q2b", "--set", "control.u_r=1e305"], "left the finite numbers"),
        (
            ["run", "q1", "--set", "motion.A=[[2.0,0.0],[0.0,2.0]]", "--set", "steps=2000"],
            "step 1029: the true state x left the finite numbers",
        ),
        (["mc", "q2b", "--runs", "64", "--set", "dt=1e300", "--quiet"], "run 0 (seed "),
        (
            [
                "mc",
                "q2b",
                "--runs",
                "64",
                "--engine",
                "numpy",
                "--quiet",
                "--set",
                "motion.wheel_radius=1e160",
            ],
            "left the finite numbers",
        ),
    ],
)
def test_overflow_stops_with_the_step_and_the_quantity(cli, tmp_path: Path, args, message) -> None:
    out = tmp_path / "out"
    r = cli(*args, "--out", str(out))
    assert r.code == 2, r.out + r.err
    assert r.err.count("\n") == 1 and message in r.err, r.err
    assert "Traceback" not in r.err and not out.exists()


def test_a_preset_name_wins_over_a_folder_of_that_name(cli, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "q2b").mkdir()  # e.g. a folder of results named after the preset
    r = cli("validate", "q2b")
    assert r.code == 0 and "diff_drive motion, range_bearing" in r.out, r.out + r.err
    r = cli("validate", "./q2b")  # written as a path: the folder, which holds no scenario
    assert r.code == 2 and "record directory holding scenario.toml" in r.err
    assert cli("run", "q1", "--set", "steps=8", "--out", "q1rec").code == 0
    r = cli("validate", "q1rec")  # a record directory stands for its scenario.toml
    assert r.code == 0 and "q1" in r.out, r.err


def test_plot_and_animate_say_what_a_monte_carlo_record_is(cli, tmp_path: Path) -> None:
    mc = tmp_path / "mc"
    assert (
        cli("mc", "q1", "--runs", "8", "--set", "steps=16", "--quiet", "--out", str(mc)).code == 0
    )
    for args in (["plot", str(mc)], ["animate", str(mc), "--save", str(tmp_path / "a.gif")]):
        r = cli(*args)
        assert r.code == 2 and "got a Monte Carlo record" in r.err and "report" in r.err, r.err
        assert r.err.count("\n") == 1


def test_validate_and_presets_help_have_examples_and_filter_lists_them(cli) -> None:
    for cmd in ("validate", "presets"):
        r = cli(cmd, "--help")
        assert "examples:" in r.out, cmd
    r = cli("run", "--help")
    assert "kf, ekf" in r.out.replace("ekf, kf", "kf, ekf") and "ukf" in r.out and "pf" in r.out


BAD_EVERYWHERE = """\
name = "bad"
steps = 0
dt = -1
colour = "red"
[motion]
type = "diff_drive"
wheel_radius = 0.1
wheelbase = -0.3
noise_cov = [[0.1, 0.0], [0.0, 0.01]]
[control]
u_r = "fast"
u_l = 1.0
[initial]
state = [0.0, 0.0]
cov = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
[[sensors]]
type = "range_bearing"
every = 0
landmark = [10.0, 10.0]
noise_cov = [[0.1, 0.0], [0.0, 0.01]]
[filter]
type = "ekf"
"""


def test_validate_lists_every_error_of_a_file(cli, tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(BAD_EVERYWHERE)
    r = cli("validate", str(p))
    assert r.code == 2
    fields = [line.split(": ")[1] for line in r.err.strip().splitlines()]
    assert fields == [
        "colour",
        "steps",
        "dt",
        "motion.wheelbase",
        "control.u_r",
        "initial.state",
        "sensors[0].every",
    ], r.err
    r = cli("run", str(p), "--out", str(tmp_path / "o"))  # other commands: one line, a count
    assert r.code == 2 and r.err.count("\n") == 1 and "and 6 more" in r.err, r.err
    assert not (tmp_path / "o").exists()


def test_validate_warns_about_a_scenario_that_never_updates_or_runs_long(cli) -> None:
    r = cli("validate", "q2b", "--set", "sensors[0].every=2000")
    assert r.code == 0 and "sensors[0].every: 2000 is more than steps (1006)" in r.err, r.err
    assert "the filter only predicts" in r.err
    r = cli("validate", "q2b", "--set", "filter.type=pf", "--set", "filter.particles=1000000")
    assert r.code == 0 and "minutes for one run" in r.err, r.err
    r = cli("validate", "q2b")
    assert r.code == 0 and r.err == ""


def test_the_parser_knows_every_command_the_cli_runs() -> None:
    from beliefsim.cli import COMMANDS
    from beliefsim.cli.parser import COMMAND_NAMES

    assert tuple(COMMANDS) == COMMAND_NAMES


def test_validate_names_once_describes_data_runs_and_warns_what_never_happens(cli) -> None:  # type: ignore[no-untyped-def]
    """`validate` said `ok: q2b: q2b: ...`, called a data run's sensor `linear every 1`,
    and said nothing of a segment that starts after the run ends or of a max_range that
    no landmark is ever within (the run then reports 0/0 updates)."""
    r = cli("validate", "q2b")
    assert r.code == 0 and r.out.strip() == (
        "ok: q2b: diff_drive motion, range_bearing every 8, ekf, 1006 steps of 0.125 s"
    ), r.out
    r = cli("validate", "examples/plaza2/data")
    assert r.code == 0 and r.out.startswith("ok: examples/plaza2/data (Plaza2): "), r.out
    assert "range of 4 landmarks from the data" in r.out and "4090 steps from controls.csv" in r.out
    assert "every 1" not in r.out and not r.err
    r = cli("validate", "q2b", "--set", "sensors[0].max_range=2.0",
            "--set", "control.segments=[{t = 500.0, u_r = 1.0}]")  # fmt: skip
    assert r.code == 0
    warnings = r.err.strip().splitlines()
    reach = "warning: sensors[0].max_range: 2 m, but no landmark comes closer than"
    assert any(w.startswith(reach) and "it never reports" in w for w in warnings), r.err
    assert any("control.segments[0].t: 500 s is not before the run ends" in w
               for w in warnings), r.err  # fmt: skip
    # and a max_range the robot does come within: no warning
    r = cli("validate", "q2b", "--set", "sensors[0].max_range=15.0")
    assert r.code == 0 and "max_range" not in r.err

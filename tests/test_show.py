"""`beliefsim show` prints a scenario resolved as the TOML `run` accepts (presets, data
runs from anywhere, models named in Python); `beliefsim completion` gives the shell's
tab completion of every command and option."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("preset", ["q1", "q2b"])
def test_show_prints_a_file_that_runs_as_the_preset(tmp_path: Path, cli, preset: str) -> None:  # type: ignore[no-untyped-def]
    res = cli("show", preset, "--set", "steps=200", "--filter", "ukf" if preset == "q2b" else "kf")
    assert res.code == 0, res.err
    (tmp_path / "mine.toml").write_text(res.out)
    flt = "ukf" if preset == "q2b" else "kf"
    a = cli("run", preset, "--set", "steps=200", "--filter", flt, "--out", str(tmp_path / "a"))
    b = cli("run", str(tmp_path / "mine.toml"), "--out", str(tmp_path / "b"))
    assert a.code == 0 and b.code == 0, (a.err, b.err)
    for name in ("steps.csv", "summary.json", "scenario.toml"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_show_of_a_data_run_names_its_files_by_absolute_paths(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    res = cli("show", str(ROOT / "examples" / "pendulum" / "data.toml"))
    assert res.code == 0, res.err
    assert res.out.startswith("# imports the module pendulum_models (")
    assert f'controls = "{ROOT / "examples" / "pendulum" / "data" / "controls.csv"}"' in res.out
    here = ROOT / "examples" / "pendulum" / "shown.toml"  # beside its module, as it says
    try:
        here.write_text(res.out)
        a = cli("run", str(here), "--out", str(tmp_path / "a"))
    finally:
        here.unlink()
    b = cli("run", str(ROOT / "examples" / "pendulum" / "data.toml"), "--out", str(tmp_path / "b"))
    assert a.code == 0 and b.code == 0, (a.err, b.err)
    assert (tmp_path / "a" / "steps.csv").read_bytes() == (
        tmp_path / "b" / "steps.csv"
    ).read_bytes()


def test_show_refuses_a_bad_scenario_in_one_line(cli) -> None:  # type: ignore[no-untyped-def]
    from conftest import assert_refused

    assert_refused(cli("show", "q2b", "--set", "sensors[0].every=0"), "sensors[0].every",
                   "expected a positive integer")  # fmt: skip


def test_completion_completes_commands_and_options_in_bash(cli) -> None:  # type: ignore[no-untyped-def]
    res = cli("completion", "bash")
    assert res.code == 0, res.err
    script = res.out

    def complete(*words: str) -> list[str]:
        cw = " ".join(f"'{w}'" for w in ("beliefsim", *words))
        line = " ".join(("beliefsim", *words))
        reply = "printf '%s\\n' \"${COMPREPLY[@]}\""
        prog = (f"{script}\nCOMP_WORDS=({cw}); COMP_CWORD={len(words)}; COMP_LINE='{line}'; "
                f"COMP_POINT={len(line)}; _shtab_beliefsim; {reply}")  # fmt: skip
        r = subprocess.run(["bash", "-c", prog], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        return r.stdout.split()

    assert complete("ru") == ["run"]
    assert "show" in complete("sh") and "validate" in complete("va")
    assert complete("run", "--fil") == ["--filter"]
    assert set(complete("mc", "--eng")) == {"--engine"}
    for shell in ("zsh", "tcsh"):
        assert cli("completion", shell).code == 0

"""Shared fixtures: headless environment, CLI runner, cached preset runs."""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from beliefsim.cli import main
from beliefsim.record.model import RunRecord
from beliefsim.scenarios import load
from beliefsim.sim.runner import run

ROOT = Path(__file__).resolve().parents[1]


def doc_pages() -> list[Path]:
    """The README and every page of the documentation site (docs/), in a fixed order."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


@cache
def docs_text() -> str:
    """What the README and the docs say, whitespace collapsed: where a test checks that
    a measured number or message is written down as measured."""
    return " ".join(" ".join(p.read_text("utf-8").split()) for p in doc_pages())


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]):
    """Run `beliefsim ARGS...` in-process; returns exit code, stdout, stderr."""

    def _run(*args: str) -> CliResult:
        try:
            code = main(list(args))
        except SystemExit as e:  # argparse exits for --help and usage errors
            code = int(e.code or 0)
        cap = capsys.readouterr()
        return CliResult(code, cap.out, cap.err)

    return _run


def assert_refused(res: CliResult, field: str, says: str, out: Path | None = None) -> None:
    """A bad input's contract: exit 2, one line on stderr naming the field and saying what
    was expected, and nothing written to ``out``."""
    assert res.code == 2, res.err
    lines = res.err.strip().splitlines()
    assert len(lines) == 1, res.err
    assert field in lines[0] and says in lines[0], lines[0]
    assert out is None or not out.exists()


@cache
def preset_run(name: str, seed: int = 0) -> RunRecord:
    """A cached run of a preset (records are immutable by convention: do not modify)."""
    return run(load(name, seed=seed))


#: Test modules that compile the engine's numba kernels (minutes on a fresh clone, where
#: numba's cache is empty): one xdist worker runs them all (``--dist loadgroup``), so the
#: kernels compile once per run, not once per worker. (The notebooks in the group too
#: made the run slower: 11m48s against 10m45s.)
COMPILING = ("test_engine.py", "test_montecarlo.py")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in COMPILING:
            item.add_marker(pytest.mark.xdist_group("numba"))

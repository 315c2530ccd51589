"""Shared fixtures: headless environment, CLI runner, cached preset runs."""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

from beliefsim.cli import main
from beliefsim.record.model import RunRecord
from beliefsim.scenarios import load
from beliefsim.sim.runner import run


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


@cache
def preset_run(name: str, seed: int = 0) -> RunRecord:
    """A cached run of a preset (records are immutable by convention: do not modify)."""
    return run(load(name, seed=seed))

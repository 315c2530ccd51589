"""Run records: the steps.csv schema in one place, the writer and the reader."""

from pathlib import Path

from beliefsim.record.model import EVENTS, RunRecord, Skip
from beliefsim.record.schema import columns
from beliefsim.record.writer import write_run

__all__ = ["EVENTS", "RunRecord", "Skip", "columns", "load_run", "write_run"]


def load_run(path: str | Path) -> RunRecord:
    """beliefsim.record.reader.load_run (imported on first use: `run` never reads)."""
    from beliefsim.record.reader import load_run as _load_run

    return _load_run(path)

"""Run records: the steps.csv schema in one place, the writer and the reader."""

from beliefsim.record.model import EVENTS, RunRecord, Skip
from beliefsim.record.reader import load_run
from beliefsim.record.schema import columns
from beliefsim.record.writer import write_run

__all__ = ["EVENTS", "RunRecord", "Skip", "columns", "load_run", "write_run"]

"""The tutorials run (nbclient, a fresh kernel each, in a process of its own so that no
event loop or thread a test left behind reaches it), and they are kept in git without
their outputs.

nbclient sometimes waits out a cell's whole timeout on the cell that shows ipywidgets
sliders (jupyter/nbclient#312, open: the kernel's "idle" on iopub never arrives; the
cell's outputs are complete and nbclient moves on without an error). Measured here:
1 run in 5 of notebook 02 took 34 s instead of 5 s with a 30 s timeout, and 242 s
with 240 s. The cells take under 15 s, so the timeout is 90 s: a stall costs at most
that, and the child prints when each cell started and ended for a failure message.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))

RUN = """
import sys, time
import nbformat
from nbclient import NotebookClient
src, out = sys.argv[1], sys.argv[2]
nb = nbformat.read(src, as_version=4)
t0 = time.monotonic()
def said(what, **kw):  # where a stalled run stood, for the failure message
    print(f"{time.monotonic() - t0:7.1f} s {what} {kw.get('cell_index', '')}", file=sys.stderr)
NotebookClient(nb, timeout=90, kernel_name="python3",
               resources={"metadata": {"path": sys.argv[3]}},
               on_notebook_start=lambda **kw: said("kernel started"),
               on_cell_start=lambda **kw: said("cell", **kw),
               on_cell_executed=lambda **kw: said("done", **kw)).execute()
said("shut down")
nbformat.write(nb, out)
"""


def test_there_are_tutorials() -> None:
    assert len(NOTEBOOKS) >= 2


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_notebook_is_stored_without_outputs(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, path.name


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_notebook_runs(path: Path, tmp_path: Path) -> None:
    out = tmp_path / path.name
    r = subprocess.run(
        [sys.executable, "-c", RUN, str(path), str(out), str(path.parent)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    nb = nbformat.read(out, as_version=4)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]  # fmt: skip
    assert not errors
    # the figures show inline (ours are made without pyplot: the API registers them)
    for c in nb.cells:
        if c.cell_type == "code" and c.source.rstrip().endswith(
            ('plot("trajectory")', 'plot("consistency")')
        ):
            assert any("image/png" in o.get("data", {}) for o in c.outputs), c.source

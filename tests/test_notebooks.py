"""The tutorials run (nbclient, a fresh kernel each, in a process of its own so that no
event loop or thread a test left behind reaches it), and they are kept in git without
their outputs.

nbclient sometimes waits out a cell's whole timeout on the cell that shows ipywidgets
sliders (jupyter/nbclient#312, open). The cause: the execute reply reaches the shell
socket while nobody waits on it, and zmq's poll is not woken again, so
`shell_channel.get_msg(timeout=T)` returns that reply only when T runs out (the cell's
outputs are complete and nbclient moves on without an error). Measured here: 1 run in
12 of notebook 02 took 96 s instead of 8 s with a 90 s timeout. The child below
therefore polls its channels again every 0.25 s until the caller's timeout, which
finds a reply that is already there: 0 stalls in 60 runs. The timeout (120 s, cells
take under 15 s) is then only for a real hang, and the child prints when each cell
started and ended for the failure message.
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
from queue import Empty
import nbformat
from nbclient import NotebookClient
src, out = sys.argv[1], sys.argv[2]
nb = nbformat.read(src, as_version=4)
t0 = time.monotonic()
def said(what, **kw):  # where a stalled run stood, for the failure message
    print(f"{time.monotonic() - t0:7.1f} s {what} {kw.get('cell_index', '')}", file=sys.stderr)
def polled(channel):  # the lost wake-up of nbclient#312: look again every 0.25 s
    get = channel.get_msg
    async def get_msg(timeout=None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = 0.25 if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                return await get(timeout=min(0.25, left))
            except Empty:
                if deadline is not None and time.monotonic() >= deadline:
                    raise
    channel.get_msg = get_msg
def started(**kw):
    polled(client.kc.shell_channel)
    polled(client.kc.iopub_channel)
    said("kernel started")
client = NotebookClient(nb, timeout=120, kernel_name="python3",
                        resources={"metadata": {"path": sys.argv[3]}},
                        on_notebook_start=started,
                        on_cell_start=lambda **kw: said("cell", **kw),
                        on_cell_executed=lambda **kw: said("done", **kw))
client.execute()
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

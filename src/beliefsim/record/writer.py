"""Writing a run record atomically (SPEC, "The run record").

The three files are written into a temporary sibling directory, which is then
renamed to the final name: a reader never sees a half-written record, and an
interrupted or rejected run leaves no output directory behind. An existing
record (or empty directory) at the target is replaced; any other directory is
refused, so a mistyped --out never deletes a user's files.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from beliefsim.errors import RecordError
from beliefsim.record.model import EVENTS, RunRecord
from beliefsim.record.schema import columns, cov_pairs
from beliefsim.record.summary import summarize
from beliefsim.scenarios import dumps as scenario_dumps

RECORD_FILES = ("scenario.toml", "steps.csv", "summary.json")


def _cell(x: float) -> str:
    return "" if math.isnan(x) else repr(x)


def steps_csv(record: RunRecord) -> str:
    """The steps.csv text: floats by ``repr`` (exact doubles), empty cells for NaN."""
    n = len(record.state_names)
    iu = np.array(cov_pairs(n))
    header = ",".join(columns(record.state_names, record.measurement_names))
    # One float block per row: u, truth, mean, P upper triangle, z, nu, nis, nees.
    block = np.concatenate(
        [
            record.u,
            record.truth,
            record.mean,
            record.cov[:, iu[:, 0], iu[:, 1]],
            record.z,
            record.nu,
            record.nis[:, None],
            record.nees[:, None],
        ],
        axis=1,
    )
    t = record.t
    lines = [header]
    for k, tk, ev, row in zip(
        record.k.tolist(), t.tolist(), record.event.tolist(), block.tolist(), strict=True
    ):
        # repr of NaN is "nan", which no other float's repr contains: drop it to ""
        lines.append(f"{k},{tk!r},{EVENTS[ev]}," + ",".join(map(repr, row)).replace("nan", ""))
    return "\n".join(lines) + "\n"


def _json_ready(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_ready(v) for v in obj]
    return obj


def summary_json(record: RunRecord) -> str:
    """The summary.json text (sorted keys are not used: the order is the contract's)."""
    return json.dumps(_json_ready(summarize(record)), indent=2, allow_nan=False) + "\n"


def _is_replaceable(path: Path) -> bool:
    if not path.is_dir():
        return False
    entries = {p.name for p in path.iterdir()}
    return not entries or "steps.csv" in entries or "summary.json" in entries


def check_writable(out: Path | str) -> None:
    """Fail early (before long work) when ``out`` could not receive a record.

    The same RecordError write_files would raise: ``out`` holds something other
    than a beliefsim record, or its nearest existing parent is not writable.
    """
    out = Path(out)
    if out.exists() and not _is_replaceable(out):
        kind = "a directory with other files" if out.is_dir() else "a file"
        raise RecordError(f"--out {out}: expected a new directory or a run record, got {kind}")
    parent = out.parent if str(out.parent) else Path(".")
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise RecordError(f"--out {out}: cannot write there: {parent} is not a writable directory")


def _fresh_dir(parent: Path, name: str, suffix: str) -> Path:
    """A new, empty, ordinary (umask) directory ``parent/.name.<unique>suffix``.

    What tempfile.mkdtemp does, without importing tempfile at every start: the process
    id and a clock make the name; a clash only means trying the next one.
    """
    stamp = time.monotonic_ns()
    for attempt in range(1000):
        path = parent / f".{name}.{os.getpid()}-{stamp}-{attempt}{suffix}"
        try:
            os.mkdir(path)
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"no fresh directory name beside {parent / name}")


def write_files(out: Path, files: dict[str, str | bytes]) -> Path:
    """Atomically make directory ``out`` holding exactly ``files`` (name -> content).

    RecordError (one line, naming --out) when ``out`` cannot be written or holds
    something other than a run record.
    """
    out = Path(out)
    if out.exists() and not _is_replaceable(out):
        kind = "a directory with other files" if out.is_dir() else "a file"
        raise RecordError(f"--out {out}: expected a new directory or a run record, got {kind}")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = _fresh_dir(parent, out.name, ".tmp")
    except OSError as e:
        raise RecordError(f"--out {out}: cannot write there: {e.strerror or e}") from None
    try:
        for name, content in files.items():
            data = content.encode("utf-8") if isinstance(content, str) else content
            with open(tmp / name, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        old: Path | None = None
        if out.exists():
            old = _fresh_dir(parent, out.name, ".old")
            os.replace(out, old / "record")
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise RecordError(f"--out {out}: cannot write there: {e.strerror or e}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def smoothed_columns(state_names: tuple[str, ...]) -> list[str]:
    """smoothed.csv: k, t, smooth_<s>, Ps_<a>_<b> (upper triangle), nees_smooth."""
    n = len(state_names)
    return (
        ["k", "t"]
        + [f"smooth_{s}" for s in state_names]
        + [f"Ps_{state_names[a]}_{state_names[b]}" for a, b in cov_pairs(n)]
        + ["nees_smooth"]
    )


def smoothed_csv(record: RunRecord) -> str:
    """The smoother's estimate at the end of each step k = 0..K, with its NEES."""
    from beliefsim.analysis.metrics import nees

    assert record.smoothed is not None
    ms, Ps = record.smoothed
    sc = record.scenario
    ends = record.step_end()
    truth = record.truth[ends]
    motion = sc.filter_motion()
    e = nees(motion.residual(truth, ms), Ps)
    iu = np.array(cov_pairs(len(sc.state_names)))
    block = np.concatenate([ms, Ps[:, iu[:, 0], iu[:, 1]], e[:, None]], axis=1)
    lines = [",".join(smoothed_columns(sc.state_names))]
    ks = record.k[ends]
    for k, row in zip(ks.tolist(), block.tolist(), strict=True):
        lines.append(f"{k},{_cell(k * sc.dt)}," + ",".join(_cell(x) for x in row))
    return "\n".join(lines) + "\n"


def write_run(record: RunRecord, out: Path | str) -> Path:
    """Write ``record`` to directory ``out`` as scenario.toml, steps.csv and summary.json."""
    files: dict[str, str | bytes] = {
        "scenario.toml": scenario_dumps(record.scenario),
        "steps.csv": steps_csv(record),
        "summary.json": summary_json(record),
    }
    if record.smoothed is not None:
        files["smoothed.csv"] = smoothed_csv(record)
    if record.particles is not None:
        from beliefsim.record.npz import npz_bytes

        files["particles.npz"] = npz_bytes(
            {"particles": record.particles, "k": record.k, "event": record.event}
        )
    return write_files(Path(out), files)

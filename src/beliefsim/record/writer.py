"""Writing a run record atomically (SPEC, "The run record").

A new record is written into a temporary sibling directory, which is then
renamed to the final name: a reader never sees a half-written record, and an
interrupted or rejected run leaves no output directory behind. An existing run
record (or empty directory) gets the new record's files and loses the old
record's own files only; anything else is refused (record/outputs.py), so a
mistyped --out never deletes a user's files.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from beliefsim.record.maps import map_csv, map_trace_csv, smoothed_map_csv
from beliefsim.record.model import EVENTS, RunRecord
from beliefsim.record.outputs import RUN, check_dir, write_dir
from beliefsim.record.schema import columns, cov_pairs
from beliefsim.record.summary import summarize
from beliefsim.scenarios import dumps as scenario_dumps


def _cell(x: float) -> str:
    return "" if math.isnan(x) else repr(x)


def steps_csv(record: RunRecord) -> str:
    """The steps.csv text: floats by ``repr`` (exact doubles), empty cells for NaN."""
    n = len(record.state_names)
    iu = np.array(cov_pairs(n))
    sc = record.scenario
    mp = record.slam
    header = ",".join(
        columns(record.state_names, record.measurement_names, sc.labelled, sc.input_names,
                mp is not None, record.true_landmark is not None)
    )  # fmt: skip
    # One float block per row: u, truth, mean, P upper triangle, z, nu, nis, nees[, nees_map].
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
            *([] if mp is None else [mp.nees_map[:, None]]),
        ],
        axis=1,
    )
    t = record.t
    lines = [header]
    if sc.labelled:  # the sensor and landmark cells, empty where they do not apply

        def cell(i: int) -> str:
            return "" if i < 0 else str(i)

        labels = [
            f"{cell(j)},{cell(lm)},"
            for j, lm in zip(record.sensor.tolist(), record.landmark.tolist(), strict=True)
        ]
        if record.true_landmark is not None:
            labels = [f"{a}{cell(t)}," for a, t in zip(labels, record.true_landmark.tolist(),
                                                       strict=True)]  # fmt: skip
    else:
        labels = [""] * len(t)
    for k, tk, ev, lab, row in zip(
        record.k.tolist(), t.tolist(), record.event.tolist(), labels, block.tolist(), strict=True
    ):
        # repr of NaN is "nan", which no other float's repr contains: drop it to ""
        lines.append(f"{k},{tk!r},{EVENTS[ev]},{lab}" + ",".join(map(repr, row)).replace("nan", ""))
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


def check_writable(out: Path | str) -> None:
    """Fail early (before long work) when ``out`` could not receive a run record.

    The same RecordError write_run would raise (record/outputs.py: a new or empty
    directory or a run record, in a writable place).
    """
    check_dir(Path(out), RUN)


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
    from beliefsim.metrics import nees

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
    for k, tk, row in zip(ks.tolist(), record.t[ends].tolist(), block.tolist(), strict=True):
        lines.append(f"{k},{_cell(tk)}," + ",".join(_cell(x) for x in row))
    return "\n".join(lines) + "\n"


def write_run(record: RunRecord, out: Path | str) -> Path:
    """Write ``record`` to directory ``out`` as scenario.toml, steps.csv and summary.json."""
    sc = record.scenario
    data = sc.data
    files: dict[str, str | bytes] = {
        "scenario.toml": scenario_dumps(sc if data is None else replace(sc, data=data.carried())),
        "steps.csv": steps_csv(record),
        "summary.json": summary_json(record),
    }
    if data is not None:  # the record carries its data: `beliefsim run DIR` reruns it
        files |= data.files()
    files |= sc.carried_code()  # and the modules of models named module:Class beside it
    if record.smoothed is not None:
        files["smoothed.csv"] = smoothed_csv(record)
    if record.slam is not None:
        files["map.csv"] = map_csv(record)
        files["map_trace.csv"] = map_trace_csv(record)
        if record.slam.smoothed is not None:
            files["smoothed_map.csv"] = smoothed_map_csv(record)
    if record.particles is not None:
        from beliefsim.record.npz import npz_bytes

        files["particles.npz"] = npz_bytes(
            {"particles": record.particles, "k": record.k, "event": record.event}
        )
    return write_dir(Path(out), files, RUN)

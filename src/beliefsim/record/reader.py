"""Reading a run record back: ``load_run(dir)`` validates the columns and returns arrays.

Every problem is a one-line RecordError that names the file and what is wrong.
"""

from __future__ import annotations

import csv
import io
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from beliefsim.errors import RecordError, ScenarioError
from beliefsim.record.model import EVENTS, INIT, UPDATE, RunRecord, Skip
from beliefsim.record.schema import columns, cov_pairs
from beliefsim.scenarios.schema import from_dict
from beliefsim.scenarios.values import Scenario


def _float(cell: str, where: str) -> float:
    if cell == "":
        return math.nan
    try:
        x = float(cell)
    except ValueError:
        raise RecordError(f"{where}: expected a number or an empty cell, got {cell!r}") from None
    if not math.isfinite(x):
        raise RecordError(f"{where}: expected a finite number, got {cell!r}")
    return x


def _rows_known(sc: Scenario) -> bool:
    """Whether the scenario alone fixes the number of rows: a simulated run whose sensors
    report every landmark of their maps at every report (no max_range, no missed or false
    detections, no map being built), so a row more or fewer is a damaged file."""
    return sc.data is None and all(
        s.perfect and not s.estimate_landmarks and s.max_range is None for s in sc.sensors
    )


def load_run(path: Path | str) -> RunRecord:
    """The RunRecord stored in directory ``path`` (scenario.toml, steps.csv, summary.json)."""
    root = Path(path)
    if not root.is_dir():
        raise RecordError(f"{root}: expected a run record directory, got no such directory")
    from beliefsim.record.outputs import COMPARISON, MONTE_CARLO, kind_of

    kind = kind_of(root)
    if kind is MONTE_CARLO:
        raise RecordError(
            f"{root}: expected a run record, got a Monte Carlo record (its figures are "
            f"anees.png, anis.png, rmse.png beside it; `beliefsim report {root}` reads it)"
        )
    if kind is COMPARISON:
        raise RecordError(
            f"{root}: expected a run record, got a comparison's folder: name its records "
            f"({root}/<filter>) instead"
        )
    for name in ("scenario.toml", "steps.csv", "summary.json"):
        if not (root / name).is_file():
            raise RecordError(f"{root}: not a run record: missing {name}")
    try:
        raw = tomllib.loads((root / "scenario.toml").read_text("utf-8"))
        scenario = from_dict(raw, str(root / "scenario.toml"), root)
    except tomllib.TOMLDecodeError as e:
        raise RecordError(f"{root / 'scenario.toml'}: not valid TOML: {e}") from None
    except ScenarioError as e:
        raise RecordError(str(e)) from None
    try:
        summary: Any = json.loads((root / "summary.json").read_text("utf-8"))
    except json.JSONDecodeError as e:
        raise RecordError(f"{root / 'summary.json'}: not valid JSON: {e.msg}") from None
    if not isinstance(summary, dict):
        raise RecordError(f"{root / 'summary.json'}: expected a JSON object")

    csv_path = root / "steps.csv"
    text = csv_path.read_text("utf-8")
    rows = list(csv.reader(io.StringIO(text)))
    labelled = scenario.labelled
    slam = scenario.slam_sensor is not None
    truly = scenario.truly_labelled
    want = columns(scenario.state_names, scenario.measurement_names, labelled,
                   scenario.input_names, slam, truly)  # fmt: skip
    head = (5 + truly) if labelled else 3  # k, t, event[, sensor, landmark[, true_landmark]]
    if not rows:
        raise RecordError(f"{csv_path}: empty file, expected the header {','.join(want[:3])},...")
    header = rows[0]
    for i, name in enumerate(want):
        got = header[i] if i < len(header) else None
        if got != name:
            got_s = "nothing" if got is None else repr(got)
            raise RecordError(f"{csv_path}: column {i + 1}: expected {name!r}, got {got_s}")
    if len(header) != len(want):
        raise RecordError(f"{csv_path}: expected {len(want)} columns, got {len(header)}")
    if not text.endswith("\n"):
        raise RecordError(f"{csv_path}: truncated: the last line has no line end")
    body = rows[1:]
    E = len(body)
    n = len(scenario.state_names)
    M = len(scenario.measurement_names)
    expected_events = (
        1
        + scenario.steps
        + sum((scenario.steps // s.every) * max(1, len(s.landmarks)) for s in scenario.sensors)
    )
    if expected_events != E and _rows_known(scenario):
        raise RecordError(
            f"{csv_path}: truncated or padded: expected {expected_events} rows, got {E}"
        )

    k = np.empty(E, dtype=np.int64)
    times = np.empty(E)
    event = np.empty(E, dtype=np.int8)
    ids = np.full((E, 3), -1, dtype=np.int64)
    data = np.empty((E, len(want) - head))
    for r, row in enumerate(body):
        where = f"{csv_path}: line {r + 2}"
        if len(row) != len(want):
            raise RecordError(f"{where}: expected {len(want)} fields, got {len(row)}")
        try:
            k[r] = int(row[0])
        except ValueError:
            raise RecordError(f"{where}: k: expected an integer, got {row[0]!r}") from None
        times[r] = _float(row[1], f"{where}: t")
        try:
            event[r] = EVENTS.index(row[2])
        except ValueError:
            raise RecordError(
                f"{where}: event: expected one of {', '.join(EVENTS)}, got {row[2]!r}"
            ) from None
        for c in range(3, head):
            cell = row[c]
            if cell != "":
                if not cell.isdigit():
                    raise RecordError(
                        f"{where}: {want[c]}: expected an index or an empty cell, got {cell!r}"
                    )
                ids[r, c - 3] = int(cell)
        data[r] = [_float(c, f"{where}: {want[head + i]}") for i, c in enumerate(row[head:])]
    if event[0] != INIT or np.any(np.diff(k) < 0):
        raise RecordError(f"{csv_path}: expected one init row then events in time order")

    c = 0
    p = len(scenario.input_names)  # a model's own inputs: none, one, two...
    u = data[:, c : c + p]
    c += p
    truth = data[:, c : c + n]
    c += n
    mean = data[:, c : c + n]
    c += n
    pairs = cov_pairs(n)
    cov = np.empty((E, n, n))
    for a, b in pairs:
        cov[:, a, b] = cov[:, b, a] = data[:, c]
        c += 1
    z = data[:, c : c + M]
    c += M
    nu = data[:, c : c + M]
    c += M
    nis = data[:, c].copy()
    nees = data[:, c + 1].copy()
    nees_map = data[:, c + 2].copy() if slam else None

    if labelled:
        sensor, landmark = ids[:, 0].copy(), ids[:, 1].copy()
        bad = (event >= UPDATE) & ((sensor < 0) | (sensor >= len(scenario.sensors)))
        if bad.any():
            raise RecordError(
                f"{csv_path}: line {int(np.flatnonzero(bad)[0]) + 2}: sensor: expected an "
                f"index below {len(scenario.sensors)} on an update row"
            )
    else:  # one sensor: every update row is sensor 0's (its only landmark)
        sensor = np.where(event >= UPDATE, 0, -1).astype(np.int64)
        one = bool(scenario.sensors) and scenario.sensors[0].is_landmark
        landmark = np.where((event >= UPDATE) & one, 0, -1).astype(np.int64)
    skipped = tuple(
        Skip(k=int(s["k"]), sensor=int(s["sensor"]), reason=str(s["reason"]))
        for s in summary.get("skipped_updates", [])
    )
    notes = tuple(
        Skip(k=int(s["k"]), sensor=int(s["sensor"]), reason=str(s["note"]))
        for s in summary.get("filter_notes", [])
    )
    particles = None
    if (root / "particles.npz").is_file():
        try:
            with np.load(root / "particles.npz", allow_pickle=False) as zf:
                particles = zf["particles"]
        except (OSError, ValueError, KeyError) as e:
            raise RecordError(f"{root / 'particles.npz'}: unreadable: {e}") from None
        if particles.ndim != 3 or len(particles) != len(k):
            raise RecordError(
                f"{root / 'particles.npz'}: expected one cloud per row ({len(k)}), "
                f"got shape {particles.shape}"
            )
    smoothed = (
        _read_smoothed(root, scenario.state_names, k) if (root / "smoothed.csv").is_file() else None
    )
    mp = None
    if nees_map is not None:
        from beliefsim.record.maps import read_map

        mp = read_map(root, scenario, k, event, landmark, nees_map)
    return RunRecord(
        scenario=scenario,
        k=k,
        event=event,
        sensor=sensor,
        landmark=landmark,
        u=np.ascontiguousarray(u),
        truth=np.ascontiguousarray(truth),
        mean=np.ascontiguousarray(mean),
        cov=cov,
        z=np.ascontiguousarray(z),
        nu=np.ascontiguousarray(nu),
        nis=nis,
        nees=nees,
        skipped=skipped,
        notes=notes,
        particles=particles,
        smoothed=smoothed,
        times=times if scenario.data is not None else None,
        slam=mp,
        true_landmark=ids[:, 2].copy() if truly else None,
    )


def _read_smoothed(
    root: Path, names: tuple[str, ...], k: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    from beliefsim.record.writer import smoothed_columns

    path = root / "smoothed.csv"
    rows = list(csv.reader(io.StringIO(path.read_text("utf-8"))))
    want = smoothed_columns(names)
    if not rows or rows[0] != want:
        raise RecordError(f"{path}: expected the columns {', '.join(want)}")
    n = len(names)
    K = int(k[-1])
    if len(rows) - 1 != K + 1:
        raise RecordError(f"{path}: expected {K + 1} rows (k = 0..{K}), got {len(rows) - 1}")
    data = np.array(
        [[_float(c, f"{path}: row {i + 2}") for c in r[2:]] for i, r in enumerate(rows[1:])]
    )
    ms = data[:, :n]
    Ps = np.empty((K + 1, n, n))
    for c, (a, b) in enumerate(cov_pairs(n)):
        Ps[:, a, b] = Ps[:, b, a] = data[:, n + c]
    return ms, Ps

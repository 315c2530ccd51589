"""A SLAM record's map files (SPEC, "Build the map"): map.csv and map_trace.csv, written
from ``RunRecord.slam`` and read back into it.

map.csv: one row per landmark the filter placed (MAP_COLUMNS): its estimate and
covariance at the end, the time it was placed, its updates, the truth's landmark it
stands for. map_trace.csv: every placed landmark's estimate after each report of the
SLAM sensor (TRACE_COLUMNS), for the views.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from beliefsim.errors import RecordError
from beliefsim.record.model import NEW_LANDMARK, MapRecord, RunRecord
from beliefsim.record.schema import MAP_COLUMNS, TRACE_COLUMNS
from beliefsim.scenarios.values import Scenario

Array = NDArray[np.float64]


def map_csv(record: RunRecord) -> str:
    """map.csv: each landmark the filter placed, its final estimate and covariance, when
    it was placed, how many updates it had and the truth's landmark it stands for."""
    mp = record.slam
    assert mp is not None
    t = record.t
    lines = [",".join(MAP_COLUMNS)]
    for j in np.flatnonzero(mp.placed).tolist():
        (x, y), P = mp.mean[j].tolist(), mp.cov[j].tolist()
        if mp.stands_for is not None:  # an unknown association: matched to the truth
            true = str(mp.stands_for[j]) if mp.stands_for[j] >= 0 else ""
        else:
            true = str(j) if mp.truth is not None else ""  # known correspondences: j itself
        lines.append(
            f"{j},{x!r},{y!r},{P[0][0]!r},{P[0][1]!r},{P[1][1]!r},"
            f"{float(t[mp.created[j]])!r},{int(mp.updates[j])},{true}"
        )
    return "\n".join(lines) + "\n"


def map_trace_csv(record: RunRecord) -> str:
    """map_trace.csv: every placed landmark's estimate after each report (for the views)."""
    mp = record.slam
    assert mp is not None
    ends = record.step_end()
    t_of_k = record.t[ends]
    lines = [",".join(TRACE_COLUMNS)]
    for i, k in enumerate(mp.trace_k.tolist()):
        for j in np.flatnonzero(np.isfinite(mp.trace_mean[i, :, 0])).tolist():
            (x, y), P = mp.trace_mean[i, j].tolist(), mp.trace_cov[i, j].tolist()
            lines.append(
                f"{k},{float(t_of_k[k])!r},{j},{x!r},{y!r},{P[0][0]!r},{P[0][1]!r},{P[1][1]!r}"
            )
    return "\n".join(lines) + "\n"


#: smoothed_map.csv: the full-SLAM smoother's estimate of each placed landmark
SMOOTHED_COLUMNS = ("landmark", "x", "y", "P_x_x", "P_x_y", "P_y_y")


def smoothed_map_csv(record: RunRecord) -> str:
    """smoothed_map.csv: each placed landmark as the full-SLAM smoother has it."""
    mp = record.slam
    assert mp is not None and mp.smoothed is not None
    M, C = mp.smoothed
    lines = [",".join(SMOOTHED_COLUMNS)]
    for j in np.flatnonzero(mp.placed).tolist():
        (x, y), P = M[j].tolist(), C[j].tolist()
        lines.append(f"{j},{x!r},{y!r},{P[0][0]!r},{P[0][1]!r},{P[1][1]!r}")
    return "\n".join(lines) + "\n"


def read_smoothed_map(path: Path, L: int) -> tuple[Array, Array]:
    """The smoothed map of smoothed_map.csv: means (L, 2), covariances (L, 2, 2)."""
    M = np.full((L, 2), math.nan)
    C = np.full((L, 2, 2), math.nan)
    for i, r in enumerate(_rows(path, SMOOTHED_COLUMNS)):
        where = f"{path}: line {i + 2}"
        j = _index(r[0], f"{where}: landmark", L)
        x, y, pxx, pxy, pyy = (_number(c, f"{where}: {n}") for c, n in
                                zip(r[1:], SMOOTHED_COLUMNS[1:], strict=True))  # fmt: skip
        M[j] = (x, y)
        C[j] = ((pxx, pxy), (pxy, pyy))
    return M, C


def _rows(path: Path, want: tuple[str, ...]) -> list[list[str]]:
    if not path.is_file():
        raise RecordError(f"{path.parent}: not a SLAM run record: missing {path.name}")
    rows = list(csv.reader(io.StringIO(path.read_text("utf-8"))))
    if not rows or tuple(rows[0]) != want:
        raise RecordError(f"{path}: expected the columns {','.join(want)}")
    for i, r in enumerate(rows[1:]):
        if len(r) != len(want):
            raise RecordError(f"{path}: line {i + 2}: expected {len(want)} fields, got {len(r)}")
    return rows[1:]


def _number(cell: str, where: str) -> float:
    try:
        x = float(cell)
    except ValueError:
        raise RecordError(f"{where}: expected a number, got {cell!r}") from None
    if not math.isfinite(x):
        raise RecordError(f"{where}: expected a finite number, got {cell!r}")
    return x


def _index(cell: str, where: str, below: int) -> int:
    if not cell.isdigit() or int(cell) >= below:
        raise RecordError(f"{where}: expected an index below {below}, got {cell!r}")
    return int(cell)


def read_map(
    root: Path,
    scenario: Scenario,
    k: NDArray[np.int64],
    event: NDArray[np.int8],
    landmark: NDArray[np.int64],
    nees_map: Array,
) -> MapRecord:
    """The MapRecord of the SLAM record in ``root`` (its steps.csv already read: the
    rows' k, events, landmark ids and nees_map)."""
    spec = scenario.sensors[scenario.slam_sensor or 0]
    unknown = spec.association != "known"
    L = int(np.sum(event == NEW_LANDMARK)) if unknown else scenario.map_slots()
    created = np.full(L, -1, dtype=np.int64)
    for e in np.flatnonzero(event == NEW_LANDMARK).tolist():
        j = int(landmark[e])
        if not 0 <= j < L or created[j] >= 0:
            raise RecordError(
                f"{root / 'steps.csv'}: line {e + 2}: landmark: expected a landmark placed "
                f"once, below {L}, got {j}"
            )
        created[j] = e
    updates = np.zeros(L, dtype=np.int64)
    stands = np.full(L, -1, dtype=np.int64)
    lm = np.array(spec.landmarks, dtype=np.float64).reshape(-1, 2)
    path = root / "map.csv"
    for i, r in enumerate(_rows(path, MAP_COLUMNS)):
        where = f"{path}: line {i + 2}"
        j = _index(r[0], f"{where}: landmark", L)
        if created[j] < 0:
            raise RecordError(f"{where}: landmark {j} has no new_landmark row in steps.csv")
        updates[j] = int(_number(r[7], f"{where}: updates"))
        if unknown and r[8]:
            below = len(lm) if len(lm) else 2**62  # a data run: its own labels
            stands[j] = _index(r[8], f"{where}: true_landmark", below)
    trace_path = root / "map_trace.csv"
    rows = _rows(trace_path, TRACE_COLUMNS)
    ks = sorted({int(_number(r[0], f"{trace_path}: line {i + 2}: k")) for i, r in enumerate(rows)})
    at = {kk: i for i, kk in enumerate(ks)}
    T = max(1, len(ks))
    mean = np.full((T, L, 2), math.nan)
    cov = np.full((T, L, 2, 2), math.nan)
    for i, r in enumerate(rows):
        where = f"{trace_path}: line {i + 2}"
        t_i = at[int(float(r[0]))]
        j = _index(r[2], f"{where}: landmark", L)
        x, y, pxx, pxy, pyy = (_number(c, f"{where}: {n}") for c, n in
                                zip(r[3:], TRACE_COLUMNS[3:], strict=True))  # fmt: skip
        mean[t_i, j] = (x, y)
        cov[t_i, j] = ((pxx, pxy), (pxy, pyy))
    truth = lm if len(lm) == L and not unknown else None
    if unknown and len(lm):
        truth = np.where((stands >= 0)[:, None], lm[np.maximum(stands, 0)], math.nan)
    return MapRecord(
        nees_map=nees_map,
        trace_k=np.array(ks or [0], dtype=np.int64),
        trace_mean=mean,
        trace_cov=cov,
        created=created,
        updates=updates,
        truth=truth,
        stands_for=stands if unknown else None,
        smoothed=read_smoothed_map(root / "smoothed_map.csv", L)
        if (root / "smoothed_map.csv").is_file()
        else None,
    )

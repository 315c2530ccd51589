"""A run record as a Rerun recording (``.rrd``), for the viewer people use for robot data
(``beliefsim export RECORD --rrd FILE``; the ``rerun`` extra).

Two timelines: ``step`` (k) and ``time`` (the record's t, seconds). Entities:

    world/truth            the true position at each step, and its whole path (static)
    world/estimate         the estimate at the end of each step, and its whole path (static)
    world/estimate/ellipse the 95% position ellipse at the end of each step
    world/landmarks        the map the filter is given (static), numbered
    world/map              SLAM: the filter's landmarks and their 95% ellipses, per report
    world/truth/landmarks  SLAM: the true map, where known (static)
    metrics/nees, nis      per step / per update, with metrics/nees_band/{lower,upper}
    metrics/error          the position error at the end of each step

The first two states are the plane (x, y, or a state's first two: a pendulum's phase).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.errors import BeliefsimError
from beliefsim.metrics import chi2_band, ellipse_scale
from beliefsim.record.model import UPDATE, RunRecord
from beliefsim.record.outputs import MARK_TEXT, check_file, write_file

Array = NDArray[np.float64]

TRUTH = (40, 40, 40)
ESTIMATE = (31, 119, 180)
MAP = (214, 39, 40)
#: points on each ellipse's outline
OUTLINE = 48


def require_rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise BeliefsimError(
            "export --rrd: needs the Rerun SDK: pip install 'beliefsim[rerun]'"
        ) from None
    return rr


def ellipse(mean: Array, cov: Array, scale: float) -> Array:
    """The outline (OUTLINE + 1, 2) of {p : (p - mean)^T cov^-1 (p - mean) = scale}."""
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.clip(w, 0.0, None)
    a = np.linspace(0.0, 2.0 * math.pi, OUTLINE + 1)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    out: Array = mean + (circle * np.sqrt(scale * w)) @ V.T
    return out


def recording_bytes(record: RunRecord, name: str) -> bytes:
    """``record`` as the bytes of an .rrd file (application id ``beliefsim``)."""
    rr = require_rerun()
    rec = rr.RecordingStream("beliefsim", recording_id=name)
    stream = rec.binary_stream()
    sc = record.scenario
    rec.send_recording_name(f"{sc.name} ({MARK_TEXT})")  # the mark check_file looks for
    names = sc.state_names[:2]
    about = f"{MARK_TEXT}: {sc.name}, seed {sc.seed}, {sc.filter.type}; plane {names}"
    rec.log("beliefsim", rr.TextDocument(about), static=True)
    ends = record.step_end()
    t = record.t
    truth = record.truth[:, :2]
    mean = record.mean[:, :2]
    scale = ellipse_scale(0.95, 2)
    landmarks = [p for s in sc.sensors for p in s.landmarks if not s.estimate_landmarks]
    if landmarks:
        pts = np.array(landmarks, dtype=np.float64)
        rec.log("world/landmarks", rr.Points2D(pts, colors=MAP, radii=0.15,
                labels=[str(i) for i in range(len(pts))]), static=True)  # fmt: skip
    if np.isfinite(truth[ends]).all():
        rec.log("world/truth/path", rr.LineStrips2D([truth[ends]], colors=TRUTH), static=True)
    rec.log("world/estimate/path", rr.LineStrips2D([mean[ends]], colors=ESTIMATE), static=True)
    n = len(sc.state_names)
    lo, hi = chi2_band(n, 1, 0.95)
    k_end, t_end = record.k[ends], t[ends]

    def columns(path: str, rows: Any, data: Any) -> None:
        """One column per step (rows of ``ends`` where ``rows``): sent whole, not per row."""
        if rows.any():
            idx = [rr.TimeColumn("step", sequence=k_end[rows]),
                   rr.TimeColumn("time", duration=t_end[rows])]  # fmt: skip
            rec.send_columns(path, indexes=idx, columns=data)

    ones = np.ones(len(ends), dtype=np.int64)
    known = np.isfinite(truth[ends]).all(axis=1)
    pos = rr.Points2D.columns
    columns("world/truth", known, pos(positions=truth[ends][known]).partition(ones[known]))
    err = np.hypot(*(truth[ends] - mean[ends]).T)
    columns("metrics/error", known, rr.Scalars.columns(scalars=err[known]))
    columns("world/estimate", ones > 0, pos(positions=mean[ends]).partition(ones))
    P = record.cov[ends][:, :2, :2]
    ok = np.isfinite(P).all(axis=(1, 2)) & np.isfinite(mean[ends]).all(axis=1)
    outlines = [ellipse(mean[e], record.cov[e][:2, :2], scale) for e in ends[ok].tolist()]
    columns("world/estimate/ellipse", ok,
            rr.LineStrips2D.columns(strips=outlines).partition(ones[ok]))  # fmt: skip
    nees = record.nees[ends]
    fin = np.isfinite(nees)
    columns("metrics/nees", fin, rr.Scalars.columns(scalars=nees[fin]))
    for name, v in (("lower", lo), ("upper", hi)):
        columns(f"metrics/nees_band/{name}", fin, rr.Scalars.columns(scalars=np.full(fin.sum(), v)))
    for j in range(len(sc.sensors)):
        ups = np.flatnonzero((record.event == UPDATE) & (record.sensor == j))
        ups = ups[np.isfinite(record.nis[ups])]
        if len(ups):
            idx = [rr.TimeColumn("step", sequence=record.k[ups]),
                   rr.TimeColumn("time", duration=t[ups])]  # fmt: skip
            rec.send_columns(f"metrics/nis/sensor_{j}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=record.nis[ups]))  # fmt: skip
    _log_map(rr, rec, record, scale)
    rec.flush()
    data = stream.read(flush=True)
    rec.disconnect()
    return bytes(data)


def _log_map(rr: Any, rec: Any, record: RunRecord, scale: float) -> None:
    """SLAM: the filter's map after each report (its placed landmarks, their ellipses)."""
    mp = record.slam
    if mp is None:
        return
    if mp.truth is not None and np.isfinite(mp.truth).all(axis=1).any():
        true = mp.truth[np.isfinite(mp.truth).all(axis=1)]
        rec.log("world/truth/landmarks", rr.Points2D(true, colors=TRUTH, radii=0.1), static=True)
    t = record.t
    for row, k in enumerate(mp.trace_k.tolist()):
        placed = np.isfinite(mp.trace_mean[row, :, 0])
        if not placed.any():
            continue
        rows = np.flatnonzero(record.k == k)
        rec.set_time("step", sequence=int(k))
        rec.set_time("time", duration=float(t[rows[-1]]))
        ids = np.flatnonzero(placed)
        pts = mp.trace_mean[row, ids]
        rec.log("world/map", rr.Points2D(pts, colors=MAP, radii=0.1,
                labels=[str(i) for i in ids.tolist()]))  # fmt: skip
        rec.log("world/map/ellipses", rr.LineStrips2D(
            [ellipse(pts[j], mp.trace_cov[row, i], scale) for j, i in enumerate(ids.tolist())],
            colors=MAP))  # fmt: skip


def export_rrd(record: RunRecord, path: Path | str) -> Path:
    """Write ``record`` to ``path`` (.rrd): never over a file beliefsim did not write."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise BeliefsimError(f"--rrd {path}: expected a file name ending in .rrd")
    check_file(path, "--rrd")
    data = recording_bytes(record, record.scenario.name)
    return write_file(path, data, "--rrd")

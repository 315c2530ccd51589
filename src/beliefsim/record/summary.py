"""summary.json: the numbers of one run, computed from its RunRecord alone.

RMSE and mean NEES are taken over the belief at the end of each step k = 1..K
(the posterior where an update happened, the prior elsewhere); mean NIS over the
updates that were applied; covariance change over those updates, from the
position block of P before (the predict row) and after (the update row).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from beliefsim._version import __version__
from beliefsim.angles import wrap
from beliefsim.gaussian import ellipse_area
from beliefsim.metrics import ellipse_scale
from beliefsim.record.model import REJECTED, RunRecord

CONFIDENCE = 0.95


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _mean_last(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "last": None}
    return {"mean": _finite_or_none(float(np.mean(values))), "last": _finite_or_none(values[-1])}


def errors(record: RunRecord) -> np.ndarray:
    """truth - mean for every event (E, n), angular components wrapped."""
    err = record.truth - record.mean
    for i, a in enumerate(record.scenario.truth_motion().angular):
        if a:
            err[:, i] = wrap(err[:, i])
    return err


def _smoother_summary(record: RunRecord) -> dict[str, Any] | None:
    """RMSE and mean NEES of the RTS estimate over k = 1..K, like the filter's."""
    if record.smoothed is None:
        return None
    from beliefsim.metrics import nees

    ms, Ps = record.smoothed
    sc = record.scenario
    truth = record.truth[record.step_end()]
    err = sc.filter_motion().residual(truth, ms)[1:]
    e = nees(err, Ps[1:])
    ok = np.isfinite(e)
    extra: dict[str, Any] = {}
    mp = record.slam
    if mp is not None and mp.smoothed is not None and mp.truth is not None:
        placed = mp.placed & np.isfinite(mp.truth[:, 0])
        d = mp.smoothed[0][placed] - mp.truth[placed]
        extra["map_rmse_m"] = math.sqrt(float(np.mean(np.sum(d * d, axis=1))))
    if mp is not None:  # a data run's truth may not cover every step: score where it does
        known = np.isfinite(err[:, :2]).all(axis=1)
        err, e, ok = err[known], e[known], ok[known]
        if not len(err):
            return {"type": "full_slam", "file": "smoothed.csv"} | extra
    return extra | {
        "type": "full_slam" if mp is not None else "rts",
        "rmse_position_m": math.sqrt(float(np.mean(np.sum(err[:, :2] ** 2, axis=1)))),
        "rmse_heading_rad": math.sqrt(float(np.mean(err[:, 2] ** 2))) if sc.pose else None,
        "mean_nees": float(np.mean(e[ok])) if ok.any() else None,
        "file": "smoothed.csv",
    }


def summarize(record: RunRecord) -> dict[str, Any]:
    """The summary.json document of ``record``."""
    sc = record.scenario
    ends = record.step_end()[1:]  # k = 1..K
    err = errors(record)[ends]
    known = np.isfinite(err[:, :2]).all(axis=1)  # a data run may lack truth somewhere
    heading = sc.pose
    pos_rmse: float | None = None
    head_rmse: float | None = None
    if known.any():
        e = err[known]
        with np.errstate(over="ignore"):  # an error too large to square: no RMSE (null)
            pos_rmse = math.sqrt(float(np.mean(np.sum(e[:, :2] ** 2, axis=1))))
            head_rmse = math.sqrt(float(np.mean(e[:, 2] ** 2))) if heading else None
    nees_end = record.nees[ends]
    defined = np.isfinite(nees_end)

    ups = record.updates()
    applied = [i for i in ups.tolist() if math.isfinite(record.nis[i])]
    c = ellipse_scale(CONFIDENCE, 2)
    tr_b, tr_a, ar_b, ar_a = [], [], [], []
    for i in applied:
        before = i - 1  # the row before an update is its step's predict row or a prior update
        Pb, Pa = record.cov[before], record.cov[i]
        tr_b.append(float(np.trace(Pb)))
        tr_a.append(float(np.trace(Pa)))
        ar_b.append(ellipse_area(Pb[:2, :2], c))
        ar_a.append(ellipse_area(Pa[:2, :2], c))

    nis_by_sensor = []
    for j, spec in enumerate(sc.sensors):
        vals = [record.nis[i] for i in applied if record.sensor[i] == j]
        nis_by_sensor.append(
            {
                "sensor": j,
                "type": spec.type,
                "dof": len(spec.measurement_names),
                "updates": len(vals),
                "mean_nis": _finite_or_none(float(np.mean(vals))) if vals else None,
            }
        )
    out: dict[str, Any] = {
        "scenario": sc.name,
        "seed": sc.seed,
        "filter": sc.filter.type,
        "steps": sc.steps,
        "dt": sc.dt,
        "duration_s": sc.steps * sc.dt if sc.data is None else float(record.t[-1] - record.t[0]),
        "updates": len(ups),
        "updates_applied": len(applied),
        "updates_skipped": len(record.skipped),
        "rmse_position_m": pos_rmse,
        "rmse_heading_rad": head_rmse,
        "mean_nees": _finite_or_none(float(np.mean(nees_end[defined]))) if defined.any() else None,
        "nees_dof": len(sc.state_names),
        "nees_steps": int(defined.sum()),
        "mean_nis": _finite_or_none(float(np.mean(record.nis[applied]))) if applied else None,
        "nis_by_sensor": nis_by_sensor,
        "covariance_change": {
            "confidence": CONFIDENCE,
            "ellipse_scale": c,
            "trace_before": _mean_last(tr_b),
            "trace_after": _mean_last(tr_a),
            "area_before_m2": _mean_last(ar_b),
            "area_after_m2": _mean_last(ar_a),
        },
        "skipped_updates": [
            {"k": s.k, "t": s.k * sc.dt, "sensor": s.sensor, "reason": s.reason}
            for s in record.skipped
        ],
        "smoother": _smoother_summary(record),
        "filter_notes": [
            {"k": s.k, "t": s.k * sc.dt, "sensor": s.sensor, "note": s.reason} for s in record.notes
        ],
        "version": __version__,
    }
    if any(s.gate is not None for s in sc.sensors):
        rej = np.flatnonzero(record.event == REJECTED)
        out["updates_rejected"] = len(rej)
        out["rejected_by_sensor"] = [int(np.sum(record.sensor[rej] == j)) for j in
                                     range(len(sc.sensors))]  # fmt: skip
    if sc.data is not None:
        out["truth"] = _truth_note(record, known, defined)
    if record.slam is not None:
        out |= _map_summary(record)
    if any(s.association != "known" for s in sc.sensors):
        from beliefsim.record.association import association_counts

        out["association"] = association_counts(record)
    return out


def _map_summary(record: RunRecord) -> dict[str, Any]:
    """What a SLAM run adds: how many landmarks it placed, the map's RMSE against the
    truth's map (over the landmarks matched to it: with known correspondences, each
    its own), and the mean NEES of the whole state at the end of each step."""
    mp = record.slam
    assert mp is not None
    out: dict[str, Any] = {"landmarks_estimated": int(mp.placed.sum())}
    rmse = None
    if mp.truth is not None:
        matched = mp.placed & np.isfinite(mp.truth[:, 0])
        if matched.any():
            e = mp.mean[matched] - mp.truth[matched]
            rmse = math.sqrt(float(np.mean(np.sum(e * e, axis=1))))
    out["map_rmse_m"] = rmse

    nm = mp.nees_map[record.step_end()[1:]]
    ok = np.isfinite(nm)
    out["mean_nees_map"] = _finite_or_none(float(np.mean(nm[ok]))) if ok.any() else None
    out["jacobians"] = record.scenario.filter.jacobians
    out["map_files"] = ["map.csv", "map_trace.csv"]
    return out


def _truth_note(record: RunRecord, known: np.ndarray, defined: np.ndarray) -> str:
    """What a data run's errors and NEES rest on (or why there are none)."""
    sc = record.scenario
    if sc.data.truth_t is None:
        return "no truth file: RMSE and NEES left out"
    note = f"errors at {int(known.sum())} of {len(known)} steps (the truth file's time span)"
    if not defined.any():
        missing = [s for s in sc.state_names if s not in sc.motion.state_names]
        why = f"the truth has no {', '.join(missing)}" if missing else "no truth at any step"
        note += f"; NEES left out: {why}"
    return note

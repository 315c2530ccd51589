"""What a measurement does: each update of a run record, in numbers (issue 4).

For update row e (prior = row e - 1, the belief just before it):
  innovation nu and its NIS (recorded); the gain K = P- H^T S^-1 with H the
  filter's Jacobian at the prior mean and S = H P- H^T + R, recomputed from the
  recorded P- (K nu then reproduces the recorded change of the mean, which is
  checked); trace(P) and the 95% position-ellipse area before and after, and
  their reduction in percent; how far the position estimate moved, and what
  fraction of the way to the robot position the measurement implies (linear
  sensor: the least-squares position; range/bearing: the landmark minus the
  measured range along the measured bearing, with the prior heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.analysis.geometry import measurement_points
from beliefsim.errors import ModelError
from beliefsim.filters.ekf import update_entries
from beliefsim.gaussian import ellipse_area
from beliefsim.metrics import ellipse_scale
from beliefsim.record.model import RunRecord

Array = NDArray[np.float64]


@dataclass(frozen=True)
class UpdateEffect:
    """The numbers of one update."""

    row: int
    k: int
    t: float
    sensor: int
    landmark: int  # -1 for a linear sensor
    z: tuple[float, ...]
    innovation: tuple[float, ...]
    nis: float
    gain: tuple[tuple[float, ...], ...]
    trace_before: float
    trace_after: float
    area_before: float
    area_after: float
    moved_m: float
    toward_measurement: float  # fraction of the prior-to-measured-position distance

    @property
    def trace_reduction_pct(self) -> float:
        return 100.0 * (1.0 - self.trace_after / self.trace_before) if self.trace_before else 0.0

    @property
    def area_reduction_pct(self) -> float:
        return 100.0 * (1.0 - self.area_after / self.area_before) if self.area_before else 0.0


def update_effects(record: RunRecord, confidence: float = 0.95) -> list[UpdateEffect]:
    """One UpdateEffect per applied update of ``record``, in time order."""
    sc = record.scenario
    models = sc.filter_models()
    c = ellipse_scale(confidence, 2)
    implied = {m.row: m.robot for m in measurement_points(record)}
    angular = sc.filter_motion().angular
    out = []
    for e in record.updates().tolist():
        if not math.isfinite(record.nis[e]):
            continue  # skipped: listed in summary.json
        j = int(record.sensor[e])
        lm = int(record.landmark[e])
        model = models[j][max(lm, 0)]
        prior_mean, Pm = record.mean[e - 1], record.cov[e - 1]
        Pp = record.cov[e]
        keep: dict[str, Any] = {}
        K = np.full((len(prior_mean), len(model.names)), math.nan)
        if not sc.sensors[j].estimate_landmarks:  # SLAM: the gain spans the map, unrecorded
            try:  # the filters' own update, for its gain
                update_entries(prior_mean.tolist(), Pm.tolist(), record.z_of(e).tolist(),
                               model, angular, keep)  # fmt: skip
            except ModelError:  # a model written in Python, read back without its code
                pass
            else:
                K = np.array(keep["K"], dtype=np.float64)
        moved = float(np.hypot(*(record.mean[e, :2] - prior_mean[:2])))
        target = implied[e] - prior_mean[:2] if e in implied else np.zeros(2)
        dist = float(np.hypot(*target))
        toward = (
            float(np.dot(record.mean[e, :2] - prior_mean[:2], target) / dist**2)
            if dist > 0
            else math.nan
        )
        out.append(
            UpdateEffect(
                row=e,
                k=int(record.k[e]),
                t=float(record.t[e]),
                sensor=j,
                landmark=lm,
                z=tuple(record.z_of(e).tolist()),
                innovation=tuple(record.nu_of(e).tolist()),
                nis=float(record.nis[e]),
                gain=tuple(tuple(row) for row in K.tolist()),
                trace_before=float(np.trace(Pm)),
                trace_after=float(np.trace(Pp)),
                area_before=ellipse_area(Pm[:2, :2], c),
                area_after=ellipse_area(Pp[:2, :2], c),
                moved_m=moved,
                toward_measurement=toward,
            )
        )
    return out


def effect_statistics(effects: list[UpdateEffect]) -> dict[str, dict[str, float]]:
    """Mean, median, min and max over updates of the main quantities."""
    cols = {
        "NIS": [u.nis for u in effects],
        "trace before": [u.trace_before for u in effects],
        "trace after": [u.trace_after for u in effects],
        "trace reduction (%)": [u.trace_reduction_pct for u in effects],
        "area before (m²)": [u.area_before for u in effects],
        "area after (m²)": [u.area_after for u in effects],
        "area reduction (%)": [u.area_reduction_pct for u in effects],
        "mean moved (m)": [u.moved_m for u in effects],
        "fraction of the way to the measurement": [u.toward_measurement for u in effects],
    }
    out = {}
    for name, vals in cols.items():
        v = np.array([x for x in vals if math.isfinite(x)])
        if len(v):
            out[name] = {
                "mean": float(v.mean()),
                "median": float(np.median(v)),
                "min": float(v.min()),
                "max": float(v.max()),
            }
    return out

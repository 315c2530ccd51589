"""Geometry shared by the figures and the animation: ellipses, implied measurement points.

Pure functions of record arrays (SPEC, "Covariance ellipses").
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from beliefsim.metrics import ellipse_scale
from beliefsim.record.model import UPDATE, RunRecord
from beliefsim.scenarios.kinds import kind_of
from beliefsim.scenarios.values import SensorSpec

Array = NDArray[np.float64]


def ellipse_axes(P2: Array, confidence: float = 0.95) -> tuple[float, float, float]:
    """Semi-axes (a >= b) and the angle (rad) of a's axis, of {p : p^T P2^-1 p = c}.

    c = chi2.ppf(confidence, 2); semi-axes sqrt(c l_i) along P2's eigenvectors.
    """
    c = ellipse_scale(confidence, 2)
    w, V = np.linalg.eigh(0.5 * (P2 + P2.T))
    w = np.clip(w, 0.0, None)
    a, b = math.sqrt(c * w[1]), math.sqrt(c * w[0])
    return a, b, math.atan2(V[1, 1], V[0, 1])


def ellipse_points(
    mean2: Array, P2: Array, confidence: float = 0.95, scale: float = 1.0, n: int = 72
) -> Array:
    """(n, 2) points of the confidence ellipse about mean2, semi-axes times ``scale``."""
    a, b, ang = ellipse_axes(P2, confidence)
    t = np.linspace(0.0, 2.0 * math.pi, n)
    ca, sa = math.cos(ang), math.sin(ang)
    x = scale * (a * np.cos(t) * ca - b * np.sin(t) * sa)
    y = scale * (a * np.cos(t) * sa + b * np.sin(t) * ca)
    return np.stack([mean2[0] + x, mean2[1] + y], axis=1)


class MeasurementPoint(NamedTuple):
    """What one update row's measurement shows.

    point: where to draw it (linear sensor: the position it implies; range/bearing:
    the landmark as measured, at the measured range along the measured bearing
    from the estimated robot); origin: the ray's start (the estimated robot before
    the update) or None; robot: the robot position the measurement implies (for
    range/bearing: M minus the measured range along the measured bearing, with the
    estimated heading).
    """

    row: int
    sensor: int
    point: Array
    origin: Array | None
    robot: Array


def measurement_points(record: RunRecord) -> list[MeasurementPoint]:
    """For each update row, in time order, what its measurement shows (MeasurementPoint).

    Each sensor kind says what its z shows (scenarios/kinds: ``position`` for a sensor of
    the robot's position, ``polar`` for a landmark sensor); a kind that says neither (a
    compass, a model written in Python) draws nothing.
    """
    sc = record.scenario
    out: list[MeasurementPoint] = []
    for e in np.flatnonzero(record.event == UPDATE).tolist():
        j = int(record.sensor[e])
        spec: SensorSpec = sc.sensors[j]
        kind = kind_of(spec)
        z = record.z_of(e)
        prior = record.mean[e - 1]
        if kind.position is not None:
            pos = kind.position(spec, z)
            out.append(MeasurementPoint(e, j, pos, None, pos))
            continue
        if kind.polar is None:
            continue
        if spec.estimate_landmarks and record.slam is not None:  # the filter's own map
            mp = record.slam
            t = int(np.searchsorted(mp.trace_k, record.k[e], side="left")) - 1
            M = mp.trace_mean[t, int(record.landmark[e])] if t >= 0 else np.full(2, np.nan)
            if not np.isfinite(M).all():
                continue
        else:
            M = np.array(spec.landmarks[int(record.landmark[e])])
        th = float(prior[2])
        to_m = M - prior[:2]
        rho, beta = kind.polar(z, float(np.hypot(*to_m)), math.atan2(to_m[1], to_m[0]) - th)
        d = rho * np.array([math.cos(th + beta), math.sin(th + beta)])
        out.append(MeasurementPoint(e, j, prior[:2] + d, prior[:2].copy(), M - d))
    return out

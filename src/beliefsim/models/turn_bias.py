"""Odometry whose heading reading drifts: a heading-rate bias estimated online.

A wheel-encoder or gyro log's heading change often reads off by a steady rate (the
Plaza logs: about 0.0053 rad/s). TurnBiased is the odometry model (models/odometry.py)
with one more state, the bias b (rad/s), that the filter estimates: the interval's
turn is the reading minus b dt, and b is a random walk of ``walk`` (rad/s)^2 per second:

    theta_m = theta + (dtheta - b dt + s_t w_t) / 2
    x_k     = x + (d + s_d w_d) cos(theta_m)
    y_k     = y + (d + s_d w_d) sin(theta_m)
    theta_k = theta + dtheta - b dt + s_t w_t
    b_k     = b + sqrt(dt) w_b,            w_b ~ N(0, walk)

The noise input is the odometry's (w_d, w_t) then w_b; s_d, s_t are the odometry's
standard deviations of the reading as logged. Where the robot stands still (its speed
below ``still_below``) the turn it reads is the bias's alone: ``still_measurement``
gives that reading as a measurement of b (z = dtheta = b dt + n, n the turn floor's),
which the SLAM filter applies after the step (a heading that drifts while the robot
waits would otherwise build the map rotated).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError
from beliefsim.models.odometry import Odometry
from beliefsim.models.shapes import MotionFromEntries

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class TurnBiased(MotionFromEntries):
    """``base`` (an Odometry) with a heading-rate bias state ``turn_bias`` after theta."""

    base: Odometry
    walk: float
    #: below this speed (m/s) the robot is taken to stand still: the turn it reads over
    #: the interval is then the bias's alone (0: never)
    still_below: float = 0.0

    def __post_init__(self) -> None:
        if self.walk < 0:
            raise ModelError(f"TurnBiased.walk: expected a variance >= 0, got {self.walk}")
        S = np.zeros((3, 3))
        S[:2, :2] = self.base.noise_cov
        S[2, 2] = self.walk
        S.setflags(write=False)
        object.__setattr__(self, "_S", S)

    state_names = ("x", "y", "theta", "turn_bias")
    angular = (False, False, True, False)

    @property
    def dt(self) -> float:
        return self.base.dt

    @property
    def noise_cov(self) -> Array:
        S: Array = self._S  # type: ignore[attr-defined]
        return S

    @property
    def n(self) -> int:
        return 4

    @property
    def nw(self) -> int:
        return 3

    # -- written once, on entries (models.shapes.MotionFromEntries derives the rest)
    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        """x (4 entries: the pose and b), u (2: distance, turn as read), w (3) or None."""
        s_d, s_t = self.base.sigmas(u)
        d: Any = u[0]
        dth: Any = u[1] - x[3] * self.dt
        b: Any = x[3]
        if w is not None:
            d = d + s_d * w[0]
            dth = dth + s_t * w[1]
            b = b + math.sqrt(self.dt) * w[2]
        th = x[2] + 0.5 * dth
        return [x[0] + d * en.cos(th), x[1] + d * en.sin(th), wrap(x[2] + dth), b]

    def F_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        d = u[0]
        th = x[2] + 0.5 * (u[1] - x[3] * self.dt)
        s, c, T = en.sin(th), en.cos(th), self.dt
        return [
            [1.0, 0.0, -d * s, 0.5 * T * d * s],  # d/db of the turn (-T) through theta_m
            [0.0, 1.0, d * c, -0.5 * T * d * c],
            [0.0, 0.0, 1.0, -T],
            [0.0, 0.0, 0.0, 1.0],
        ]

    def W_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        d = u[0]
        th = x[2] + 0.5 * (u[1] - x[3] * self.dt)
        s_d, s_t = self.base.sigmas(u)
        s, c = en.sin(th), en.cos(th)
        return [
            [s_d * c, -0.5 * d * s * s_t, 0.0],
            [s_d * s, 0.5 * d * c * s_t, 0.0],
            [0.0, s_t, 0.0],
            [0.0, 0.0, math.sqrt(self.dt)],
        ]

    def standing(self, u: Array) -> bool:
        """Whether the interval's input u (2,) says the robot stood still."""
        return self.still_below > 0.0 and abs(float(u[0])) < self.still_below * self.dt

    def still_measurement(self, u: Array) -> tuple[float, float, float]:
        """Standing still, the turn read measures the bias: z = dtheta = b dt + n, with
        n the turn reading's floor: (z, dz/db, var n)."""
        return float(u[1]), self.dt, float(self.base.floor[1]) ** 2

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
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError
from beliefsim.models.odometry import GenericPrior, Odometry, stack_moments

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class TurnBiased(GenericPrior):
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

    def _turned(self, x: Array, u: Array) -> Array:
        """u with the turn corrected by each state's bias: (..., 2)."""
        out = np.array(np.broadcast_to(u, (*np.broadcast_shapes(x.shape[:-1], u.shape[:-1]), 2)))
        out[..., 1] = out[..., 1] - x[..., 3] * self.dt
        return out

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        uc = self._turned(x, u)
        s_d, s_t = self.base.sigmas(np.asarray(u, dtype=np.float64))
        d, dth = uc[..., 0], uc[..., 1]
        b = x[..., 3]
        if w is not None:
            d = d + s_d * w[..., 0]
            dth = dth + s_t * w[..., 1]
            b = b + math.sqrt(self.dt) * w[..., 2]
        th = x[..., 2] + 0.5 * dth
        return np.stack(
            [x[..., 0] + d * np.cos(th), x[..., 1] + d * np.sin(th),
             wrap(np.asarray(x[..., 2] + dth)), np.broadcast_to(b, th.shape)],
            axis=-1,
        )  # fmt: skip

    def F_x(self, x: Array, u: Array) -> Array:
        uc = self._turned(x, u)
        d = uc[..., 0]
        th = x[..., 2] + 0.5 * uc[..., 1]
        s, c, T = np.sin(th), np.cos(th), self.dt
        F = np.zeros((*th.shape, 4, 4))
        F[..., 0, 0] = F[..., 1, 1] = F[..., 2, 2] = F[..., 3, 3] = 1.0
        F[..., 0, 2] = -d * s
        F[..., 1, 2] = d * c
        F[..., 0, 3] = 0.5 * T * d * s  # d/db of the turn (-T) through theta_m
        F[..., 1, 3] = -0.5 * T * d * c
        F[..., 2, 3] = -T
        return F

    def F_w(self, x: Array, u: Array) -> Array:
        uc = self._turned(x, u)
        d = uc[..., 0]
        th = x[..., 2] + 0.5 * uc[..., 1]
        s_d, s_t = self.base.sigmas(np.asarray(u, dtype=np.float64))
        s, c = np.sin(th), np.cos(th)
        W = np.zeros((*th.shape, 4, 3))
        W[..., 0, 0] = s_d * c
        W[..., 1, 0] = s_d * s
        W[..., 0, 1] = -0.5 * d * s * s_t
        W[..., 1, 1] = 0.5 * d * c * s_t
        W[..., 2, 1] = s_t
        W[..., 3, 2] = math.sqrt(self.dt)
        return W

    def Q(self, x: Array, u: Array) -> Array:
        W = self.F_w(x, u)
        Q: Array = W @ self.noise_cov @ W.swapaxes(-1, -2)
        return Q

    def standing(self, u: Array) -> bool:
        """Whether the interval's input u (2,) says the robot stood still."""
        return self.still_below > 0.0 and abs(float(u[0])) < self.still_below * self.dt

    def still_measurement(self, u: Array) -> tuple[float, float, float]:
        """Standing still, the turn read measures the bias: z = dtheta = b dt + n, with
        n the turn reading's floor: (z, dz/db, var n)."""
        return float(u[1]), self.dt, float(self.base.floor[1]) ** 2

    def residual(self, a: Array, b: Array) -> Array:
        out = a - b
        out[..., 2] = wrap(np.asarray(out[..., 2]))
        return out

    # -- batch forms (one array per entry, beliefsim.entries): the numpy engine
    def f_entries(self, x: en.Vec, u: tuple[float, ...], w: en.Vec | None) -> en.Vec:
        X = np.stack(np.broadcast_arrays(*(np.asarray(e, dtype=np.float64) for e in x)), -1)
        W = None
        if w is not None:
            W = np.stack(np.broadcast_arrays(*(np.asarray(e, dtype=np.float64) for e in w)), -1)
        out = self.f(X, np.asarray(u, dtype=np.float64), W)
        return [out[..., i] for i in range(4)]

    def moments_entries(
        self, mean: en.Vec, P: en.Mat, u: tuple[float, ...]
    ) -> tuple[en.Vec, en.Mat]:
        """The EKF prior for a batch, from the stack forms (``stack_moments``)."""
        return self.f_entries(mean, u, None), stack_moments(self, mean, P, u)

"""An odometry-driven motion model, and states carried beside a model (a sensor's bias).

Odometry: each interval's input is the distance travelled d (m) and the heading change
dtheta (rad), as a wheel-encoder log gives them; the motion is the midpoint rule

    x_k     = x + d' cos(theta + dtheta'/2)
    y_k     = y + d' sin(theta + dtheta'/2)
    theta_k = theta + dtheta'

with d' = d + s_d(u) w_d and dtheta' = dtheta + s_t(u) w_t, w ~ N(0, noise_cov) (the
identity unless mistuned), and standard deviations that grow with the distance and the
turn:  s_d^2 = f_d^2 + (a_d d)^2,  s_t^2 = f_t^2 + (a_t dtheta)^2 + (a_td d)^2.

Augmented: a model's state followed by extra states that stay constant up to a random
walk of ``walk`` (variance per second) over the step: an online-estimated range bias.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError
from beliefsim.models.base import MotionModel, freeze_noise
from beliefsim.models.shapes import MotionFromEntries, generic_moments

Array = NDArray[np.float64]


class GenericPrior:
    """The EKF prior of a model without an entry form of its Jacobians (a model written in
    Python): from its stack forms f, F_x and Q (``generic_moments``)."""

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        return generic_moments(self, mean, cov, u)


@dataclass(frozen=True, eq=False)
class Odometry(MotionFromEntries):
    """State [x, y, theta]; input [distance, turn] of the interval; noise as above."""

    dt: float
    noise_cov: Array = field(default_factory=lambda: np.eye(2))
    distance_noise: float = 0.0  # a_d: std of d per metre travelled
    turn_noise: float = 0.0  # a_t: std of dtheta per radian turned
    turn_per_metre: float = 0.0  # a_td: std of dtheta (rad) per metre travelled
    floor: tuple[float, float] = (0.0, 0.0)  # (f_d m, f_t rad) per interval
    state_names: tuple[str, ...] = ("x", "y", "theta")
    angular: tuple[bool, ...] = (False, False, True)

    def __post_init__(self) -> None:
        freeze_noise(self, (2, 2))

    @property
    def nw(self) -> int:
        return 2

    @property
    def n(self) -> int:
        return 3

    def sigmas(self, u: Any) -> tuple[Any, Any]:
        """(s_d, s_t) of the input u (..., 2) or its entries."""
        d, dth = (u[..., 0], u[..., 1]) if isinstance(u, np.ndarray) else (u[0], u[1])
        s_d = np.sqrt(self.floor[0] ** 2 + (self.distance_noise * d) ** 2)
        s_t = np.sqrt(
            self.floor[1] ** 2 + (self.turn_noise * dth) ** 2 + (self.turn_per_metre * d) ** 2
        )
        return s_d, s_t

    # -- written once, on entries (models.shapes.MotionFromEntries derives the rest)
    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        """x (3 entries), u (2: distance, turn), w (2) or None."""
        d: en.Entry = u[0]
        dth: en.Entry = u[1]
        if w is not None:
            s_d, s_t = self.sigmas(u)
            d = d + s_d * w[0]
            dth = dth + s_t * w[1]
        th = x[2] + 0.5 * dth
        return [x[0] + d * en.cos(th), x[1] + d * en.sin(th), wrap(x[2] + dth)]

    def F_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        d = u[0]
        th = x[2] + 0.5 * u[1]
        return [[1.0, 0.0, -d * en.sin(th)], [0.0, 1.0, d * en.cos(th)], [0.0, 0.0, 1.0]]

    def W_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        d = u[0]
        th = x[2] + 0.5 * u[1]
        c, s = en.cos(th), en.sin(th)
        s_d, s_t = self.sigmas(u)
        return [[s_d * c, -0.5 * d * s * s_t], [s_d * s, 0.5 * d * c * s_t], [0.0, s_t]]


def stack(v: en.Vec) -> Array:
    """Entries (floats or per-run arrays) as one stack of states (..., n)."""
    return np.stack(np.broadcast_arrays(*(np.asarray(e, dtype=np.float64) for e in v)), -1)


def stack_moments(model: Any, mean: en.Vec, P: en.Mat, u: Any) -> en.Mat:
    """F P F^T + Q for a batch, with F = model.F_x and Q = model.Q evaluated on the
    stack of every run's mean: the EKF covariance prior of a model that has no closed
    form in entries (Q symmetrized entry by entry, as generic_moments does)."""
    X, uu = stack(mean), np.asarray(u, dtype=np.float64)
    F, Q = model.F_x(X, uu), model.Q(X, uu)
    n = len(mean)
    Fe: en.Mat = [[F[..., i, j] for j in range(n)] for i in range(n)]
    Qe: en.Mat = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            Qe[i][j] = Qe[j][i] = 0.5 * (Q[..., i, j] + Q[..., j, i])
    return en.madd(en.congruence(Fe, P), Qe)


@dataclass(frozen=True, eq=False)
class Augmented(MotionFromEntries):
    """``base``'s state followed by ``extra`` states, each a random walk of variance
    ``walk[i]`` per second; the noise input is base's w then one per extra state."""

    base: MotionModel
    extra: tuple[str, ...]
    walk: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.walk) != len(self.extra):
            raise ModelError("Augmented.walk: expected one variance per extra state")
        nb = self.base.nw
        S = np.zeros((nb + len(self.extra),) * 2)
        S[:nb, :nb] = self.base.noise_cov
        for i, q in enumerate(self.walk):
            S[nb + i, nb + i] = q * self.dt
        S.setflags(write=False)
        object.__setattr__(self, "_S", S)

    @property
    def state_names(self) -> tuple[str, ...]:
        return (*self.base.state_names, *self.extra)

    @property
    def angular(self) -> tuple[bool, ...]:
        return (*self.base.angular, *(False for _ in self.extra))

    @property
    def dt(self) -> float:
        return self.base.dt

    @property
    def noise_cov(self) -> Array:
        S: Array = self._S  # type: ignore[attr-defined]
        return S

    @property
    def n(self) -> int:
        return self.base.n + len(self.extra)

    @property
    def nw(self) -> int:
        return self.base.nw + len(self.extra)

    def standing(self, u: Array) -> bool:
        """base's (models/turn_bias.py): whether the robot stood still over u."""
        f = getattr(self.base, "standing", None)
        return bool(f is not None and f(u))

    def still_measurement(self, u: Array) -> tuple[float, float, float]:
        out: tuple[float, float, float] = self.base.still_measurement(u)  # type: ignore[attr-defined]
        return out

    # -- written once, on entries (models.shapes.MotionFromEntries derives the rest),
    # from base's own
    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        """base's f on the first states; each extra state plus its walk's noise."""
        nb, wb = self.base.n, self.base.nw
        head = self.base.f_entries(x[:nb], u, None if w is None else w[:wb])
        if w is None:
            return [*head, *x[nb:]]
        return [*head, *(en.add(a, b) for a, b in zip(x[nb:], w[wb:], strict=True))]

    def F_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        """diag(base's F, I)."""
        nb = self.base.n
        Fb = self.base.F_entries(x[:nb], u)  # type: ignore[attr-defined]
        return [[*row, *([0.0] * len(self.extra))] for row in Fb] + [
            [1.0 if j == nb + i else 0.0 for j in range(self.n)] for i in range(len(self.extra))
        ]

    def W_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        """diag(base's W, I): each extra state's own walk."""
        nb, wb = self.base.n, self.base.nw
        Wb = self.base.W_entries(x[:nb], u)  # type: ignore[attr-defined]
        return [[*row, *([0.0] * len(self.extra))] for row in Wb] + [
            [1.0 if j == wb + i else 0.0 for j in range(self.nw)] for i in range(len(self.extra))
        ]

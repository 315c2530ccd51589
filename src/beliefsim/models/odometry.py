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

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError
from beliefsim.models.base import MotionModel, freeze_noise

Array = NDArray[np.float64]


class GenericPrior:
    """The EKF prior of a model without a closed form of its own: from f, F_x and Q
    (``generic_moments``)."""

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        return generic_moments(self, mean, cov, u)


class PoseMotion(GenericPrior):
    """What a motion model of the pose [x, y, theta] with noise w ~ N(0, noise_cov)
    shares: Q = F_w noise_cov F_w^T, and the residual with the heading wrapped."""

    noise_cov: Array

    def F_w(self, x: Array, u: Array) -> Array:
        raise NotImplementedError

    @property
    def n(self) -> int:
        return 3

    def Q(self, x: Array, u: Array) -> Array:
        W = self.F_w(x, u)
        Q: Array = W @ self.noise_cov @ W.swapaxes(-1, -2)
        return Q

    def residual(self, a: Array, b: Array) -> Array:
        out = a - b
        out[..., 2] = wrap(np.asarray(out[..., 2]))
        return out


@dataclass(frozen=True, eq=False)
class Odometry(PoseMotion):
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

    def sigmas(self, u: Array) -> tuple[Any, Any]:
        """(s_d, s_t) of the input u (..., 2)."""
        d, dth = u[..., 0], u[..., 1]
        s_d = np.sqrt(self.floor[0] ** 2 + (self.distance_noise * d) ** 2)
        s_t = np.sqrt(
            self.floor[1] ** 2 + (self.turn_noise * dth) ** 2 + (self.turn_per_metre * d) ** 2
        )
        return s_d, s_t

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        d, dth = u[..., 0], u[..., 1]
        if w is not None:
            s_d, s_t = self.sigmas(u)
            d = d + s_d * w[..., 0]
            dth = dth + s_t * w[..., 1]
        th = x[..., 2] + 0.5 * dth
        return np.stack(
            [
                x[..., 0] + d * np.cos(th),
                x[..., 1] + d * np.sin(th),
                wrap(np.asarray(x[..., 2] + dth)),
            ],
            axis=-1,
        )

    def F_x(self, x: Array, u: Array) -> Array:
        d = u[..., 0]
        th = x[..., 2] + 0.5 * u[..., 1]
        F = np.zeros((*np.broadcast_shapes(x.shape[:-1], u.shape[:-1]), 3, 3))
        F[..., 0, 0] = F[..., 1, 1] = F[..., 2, 2] = 1.0
        F[..., 0, 2] = -d * np.sin(th)
        F[..., 1, 2] = d * np.cos(th)
        return F

    def F_w(self, x: Array, u: Array) -> Array:
        d = u[..., 0]
        th = x[..., 2] + 0.5 * u[..., 1]
        s_d, s_t = self.sigmas(u)
        c, s = np.cos(th), np.sin(th)
        W = np.zeros((*np.broadcast_shapes(x.shape[:-1], u.shape[:-1]), 3, 2))
        W[..., 0, 0] = s_d * c
        W[..., 1, 0] = s_d * s
        W[..., 0, 1] = -0.5 * d * s * s_t
        W[..., 1, 1] = 0.5 * d * c * s_t
        W[..., 2, 1] = s_t
        return W

    # -- batch forms (one array per entry, beliefsim.entries): the numpy engine
    def f_entries(self, x: en.Vec, u: tuple[float, ...], w: en.Vec | None) -> en.Vec:
        """f for a batch: x (3 entries), u the same in every run, w (2 entries) or None."""
        d: en.Entry = float(u[0])
        dth: en.Entry = float(u[1])
        if w is not None:
            s_d, s_t = (float(v) for v in self.sigmas(np.asarray(u, dtype=np.float64)))
            d = d + s_d * w[0]
            dth = dth + s_t * w[1]
        th = x[2] + 0.5 * dth
        return [x[0] + d * np.cos(th), x[1] + d * np.sin(th), wrap(np.asarray(x[2] + dth))]

    def moments_entries(
        self, mean: en.Vec, P: en.Mat, u: tuple[float, ...]
    ) -> tuple[en.Vec, en.Mat]:
        """The EKF prior for a batch: (f(mu, u), F_x P F_x^T + F_w noise_cov F_w^T)."""
        d = float(u[0])
        th = np.asarray(mean[2] + 0.5 * float(u[1]))
        c, s = np.cos(th), np.sin(th)
        s_d, s_t = (float(v) for v in self.sigmas(np.asarray(u, dtype=np.float64)))
        F: en.Mat = [[1.0, 0.0, -d * s], [0.0, 1.0, d * c], [0.0, 0.0, 1.0]]
        W: en.Mat = [
            [s_d * c, -0.5 * d * s * s_t],
            [s_d * s, 0.5 * d * c * s_t],
            [0.0, s_t],
        ]
        Q = en.congruence(W, en.const_mat(self.noise_cov))
        return self.f_entries(mean, u, None), en.madd(en.congruence(F, P), Q)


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


def generic_moments(model: Any, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
    """The EKF prior from the model's f, F_x and Q: (f(mu, u, 0), F P F^T + Q)."""
    F = model.F_x(mean, u)
    P = F @ cov @ F.T + model.Q(mean, u)
    P = 0.5 * (P + P.T)
    return np.asarray(model.f(mean, u), dtype=np.float64), P


@dataclass(frozen=True, eq=False)
class Augmented(GenericPrior):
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

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        nb, wb = self.base.n, self.base.nw
        head = self.base.f(x[..., :nb], u, None if w is None else w[..., :wb])
        tail = x[..., nb:] if w is None else x[..., nb:] + w[..., wb:]
        return np.concatenate([np.broadcast_to(head, (*tail.shape[:-1], nb)), tail], axis=-1)

    def F_x(self, x: Array, u: Array) -> Array:
        nb = self.base.n
        Fb = self.base.F_x(x[..., :nb], u)
        F = np.zeros((*Fb.shape[:-2], self.n, self.n))
        F[..., :nb, :nb] = Fb
        for i in range(nb, self.n):
            F[..., i, i] = 1.0
        return F

    def F_w(self, x: Array, u: Array) -> Array:
        nb, wb = self.base.n, self.base.nw
        Wb = self.base.F_w(x[..., :nb], u)
        W = np.zeros((*Wb.shape[:-2], self.n, self.nw))
        W[..., :nb, :wb] = Wb
        for i in range(len(self.extra)):
            W[..., nb + i, wb + i] = 1.0
        return W

    def Q(self, x: Array, u: Array) -> Array:
        W = self.F_w(x, u)
        Q: Array = W @ self.noise_cov @ W.swapaxes(-1, -2)
        return Q

    def standing(self, u: Array) -> bool:
        """base's (models/turn_bias.py): whether the robot stood still over u."""
        f = getattr(self.base, "standing", None)
        return bool(f is not None and f(u))

    def still_measurement(self, u: Array) -> tuple[float, float, float]:
        out: tuple[float, float, float] = self.base.still_measurement(u)  # type: ignore[attr-defined]
        return out

    def residual(self, a: Array, b: Array) -> Array:
        nb = self.base.n
        head = self.base.residual(a[..., :nb].copy(), b[..., :nb].copy())
        return np.concatenate([head, a[..., nb:] - b[..., nb:]], axis=-1)

    # -- batch forms (one array per entry, beliefsim.entries): the numpy engine
    def f_entries(self, x: en.Vec, u: tuple[float, ...], w: en.Vec | None) -> en.Vec:
        """base's f on the first states; each extra state plus its walk's noise."""
        nb, wb = self.base.n, self.base.nw
        head = self.base.f_entries(x[:nb], u, None if w is None else w[:wb])
        if w is None:
            return [*head, *x[nb:]]
        return [*head, *(en.add(a, b) for a, b in zip(x[nb:], w[wb:], strict=True))]

    def moments_entries(
        self, mean: en.Vec, P: en.Mat, u: tuple[float, ...]
    ) -> tuple[en.Vec, en.Mat]:
        """The EKF prior for a batch, F and Q from the stack forms (the cross-covariance
        of the base's states with the extra ones needs F itself, not base's closed-form
        prior): ``stack_moments``."""
        return self.f_entries(mean, u, None), stack_moments(self, mean, P, u)

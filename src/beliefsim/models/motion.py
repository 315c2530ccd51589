"""Motion models (SPEC, scenarios q1 and q2a).

LinearMotion: x_k = A x_{k-1} + B u_k + T w_k, w_k ~ N(0, Sigma_w) held over the
step (noise on the velocity, m^2/s^2), so the per-step covariance is T^2 Sigma_w.

DiffDrive: explicit Euler with the heading of the previous step,
    x_k     = x_{k-1}     + T (r u_w + w_v) cos(theta_{k-1})
    y_k     = y_{k-1}     + T (r u_w + w_v) sin(theta_{k-1})
    theta_k = theta_{k-1} + T ((r/L) u_psi + w_omega)
with u_w = (u_r + u_l)/2, u_psi = u_r - u_l, w = [w_v, w_omega] ~ N(0, Sigma_w).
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
from beliefsim.models.base import freeze_noise
from beliefsim.models.shapes import MotionFromEntries, closed_form_moments

Array = NDArray[np.float64]


def _frozen(a: Array) -> Array:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class LinearMotion(MotionFromEntries):
    """x_k = A x + B u + dt w; A (n, n), B (n, p), noise_cov Sigma_w (n, n) on the velocity.

    ``per_step``: noise_cov is the per-step process covariance Q itself (``process_cov``:
    a constant-velocity model's white-noise acceleration), x_k = A x + B u + w.
    """

    A: Array
    B: Array
    dt: float
    noise_cov: Array
    state_names: tuple[str, ...] = ("x", "y")
    angular: tuple[bool, ...] = field(default=())
    per_step: bool = False
    #: A == I (a random walk, q1): the predict needs no product with A
    A_is_identity: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        A = _frozen(self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise ModelError(f"LinearMotion.A: expected a square matrix, got shape {A.shape}")
        B = _frozen(self.B)
        if B.ndim == 1 and B.size == 0:
            B = _frozen(np.zeros((n, 0)))
        if B.ndim != 2 or B.shape[0] != n:
            raise ModelError(f"LinearMotion.B: expected shape ({n}, nu), got {B.shape}")
        S = _frozen(self.noise_cov)
        if S.shape != (n, n):
            raise ModelError(f"LinearMotion.noise_cov: expected shape ({n}, {n}), got {S.shape}")
        if len(self.state_names) != n:
            raise ModelError(f"LinearMotion.state_names: expected {n} names")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "noise_cov", S)
        object.__setattr__(self, "angular", self.angular or (False,) * n)
        g = 1.0 if self.per_step else self.dt
        object.__setattr__(self, "_G", _frozen(g * np.eye(n)))
        with np.errstate(over="ignore", invalid="ignore"):  # a dt too large: the runner says so
            Q = S if self.per_step else self.dt * self.dt * S
        object.__setattr__(self, "_Q", _frozen(Q))
        object.__setattr__(self, "A_is_identity", bool(np.array_equal(A, np.eye(n))))

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    @property
    def nw(self) -> int:
        return self.n

    @property
    def Q_step(self) -> Array:
        """The per-step process covariance T^2 Sigma_w (state independent), (n, n)."""
        Q: Array = self._Q  # type: ignore[attr-defined]
        return Q

    # ---- written once, on entries (models.shapes.MotionFromEntries derives the rest)

    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        """A x + B u (+ dt w): x (n entries), u (p entries), w (n entries) or None."""
        A = en.const_mat(self.A)
        Bu = list(self.B @ np.asarray(u, dtype=np.float64)) if len(u) else [0.0] * self.n
        out = [en.add(a, b) for a, b in zip(en.matvec(A, x), Bu, strict=True)]
        if w is not None:
            g = 1.0 if self.per_step else self.dt
            out = [en.add(o, en.mul(g, wi)) for o, wi in zip(out, w, strict=True)]
        return out

    def F_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        return en.const_mat(self.A)

    def W_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        G: Array = self._G  # type: ignore[attr-defined]
        return en.const_mat(G)

    def Q(self, x: Array, u: Array) -> Array:
        """The per-step covariance, the same at every state: Q_step (T^2 Sigma_w)."""
        return np.broadcast_to(self.Q_step, np.shape(x)[:-1] + self.Q_step.shape)

    def moments_entries(self, mean: en.Vec, P: en.Mat, u: Sequence[Any]) -> tuple[en.Vec, en.Mat]:
        """The prior (A mu + B u, A P A^T + Q): with A = I (q1) no product with A."""
        P_new = P if self.A_is_identity else en.congruence(en.const_mat(self.A), P)
        return self.f_entries(mean, u, None), en.madd(P_new, en.const_mat(self.Q_step))

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        return closed_form_moments(self, mean, cov, u)


def diff_drive_prior(
    x: Any, y: Any, th: Any, c: Any, s: Any,
    p00: Any, p01: Any, p02: Any, p11: Any, p12: Any, p22: Any,
    T: float, vs: Any, om: Any, sv: float, svw: float, sw: float,
) -> tuple[Any, ...]:  # fmt: skip
    """The differential drive's EKF prior, straight-line: floats (one run), arrays (a
    batch), and the compiled lanes' form traced from it (``engine/_forms.dd_prior_form``,
    generated by ``engine._trace``): the one formula.

    x, y, th the mean, c, s = cos, sin of th; p.. the upper triangle of P; T the step,
    vs, om the forward speed and turn rate; sv, svw, sw the entries of Sigma_w. With
    F = I + [a, b, 0]^T e_3^T (a = -T vs sin th, b = T vs cos th), F P F^T has the
    closed form below, and Q = W Sigma_w W^T = T^2 [c, s, 0; 0, 0, 1] Sigma_w [...]^T.
    Returns the mean (heading not wrapped: the caller wraps with its own) and the
    prior's upper triangle (n00, n01, n02, n11, n12, n22).
    """
    a = (-T * vs) * s
    b = (T * vs) * c
    T2 = T * T
    k_v = T2 * sv
    k_vw = T2 * svw
    # F P: rows 0, 1 gain a, b times row 2
    f02 = p02 + a * p22
    f12 = p12 + b * p22
    n02 = f02 + k_vw * c
    n12 = f12 + k_vw * s
    n22 = p22 + T2 * sw
    n00 = p00 + a * (p02 + f02) + k_v * (c * c)
    n01 = p01 + b * p02 + a * f12 + k_v * (c * s)
    n11 = p11 + b * (p12 + f12) + k_v * (s * s)
    return x + (T * vs) * c, y + (T * vs) * s, th + T * om, n00, n01, n02, n11, n12, n22


@dataclass(frozen=True, eq=False)
class DiffDrive(MotionFromEntries):
    """Differential drive, state [x, y, theta]; wheel_radius r, wheelbase L (m)."""

    wheel_radius: float
    wheelbase: float
    dt: float
    noise_cov: Array
    state_names: tuple[str, ...] = ("x", "y", "theta")
    angular: tuple[bool, ...] = (False, False, True)

    def __post_init__(self) -> None:
        freeze_noise(self, (2, 2))

    @property
    def n(self) -> int:
        return 3

    @property
    def nw(self) -> int:
        return 2

    def speeds(self, u: Array) -> tuple[Array, Array]:
        """Forward speed v = r (u_r + u_l)/2 (m/s), turn rate omega = (r/L)(u_r - u_l) (rad/s)."""
        v, omega = self.speeds_entries([u[..., 0], u[..., 1]])
        return v, omega

    # ---- written once, on entries (models.shapes.MotionFromEntries derives the rest;
    # the EKF prior has its closed form, diff_drive_prior)

    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        """x (3 entries), u (2: the wheel rates), w (2) or None."""
        vs, om = self.speeds_entries(u)
        if w is not None:
            vs = vs + w[0]
            om = om + w[1]
        T = self.dt
        th = x[2]
        return [
            x[0] + T * vs * en.cos(th),
            x[1] + T * vs * en.sin(th),
            wrap(th + T * om),
        ]

    def speeds_entries(self, u: Sequence[Any]) -> tuple[Any, Any]:
        u_r, u_l = u[0], u[1]
        vs = self.wheel_radius * 0.5 * (u_r + u_l)
        om = (self.wheel_radius / self.wheelbase) * (u_r - u_l)
        return vs, om

    def F_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        vs, _ = self.speeds_entries(u)
        T, th = self.dt, x[2]
        return [[1.0, 0.0, -T * vs * en.sin(th)], [0.0, 1.0, T * vs * en.cos(th)],
                [0.0, 0.0, 1.0]]  # fmt: skip

    def W_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        T, th = self.dt, x[2]
        return [[T * en.cos(th), 0.0], [T * en.sin(th), 0.0], [0.0, T]]

    def _moments(self, x: Any, y: Any, th: Any, c: Any, s: Any, P6: Any, u: Any) -> Any:
        """The closed-form EKF prior (diff_drive_prior), for floats (one run) or arrays (a
        batch). P6 is the upper triangle (p00, p01, p02, p11, p12, p22); c, s = cos, sin
        of theta.
        """
        vs, om = self.speeds_entries(u)
        (sv, svw), (_, sw) = self.noise_cov.tolist()
        p00, p01, p02, p11, p12, p22 = P6
        x1, y1, th1, n00, n01, n02, n11, n12, n22 = diff_drive_prior(
            x, y, th, c, s, p00, p01, p02, p11, p12, p22, self.dt, vs, om, sv, svw, sw
        )
        return (x1, y1, wrap(th1)), ((n00, n01, n02), (n01, n11, n12), (n02, n12, n22))

    def moments_entries(self, mean: en.Vec, P: en.Mat, u: Sequence[Any]) -> tuple[en.Vec, en.Mat]:
        """The EKF prior on entries: one operation per term of the closed form."""
        th = mean[2]
        P6 = (P[0][0], P[0][1], P[0][2], P[1][1], P[1][2], P[2][2])
        mu, rows = self._moments(mean[0], mean[1], th, en.cos(th), en.sin(th), P6, u)
        return list(mu), [list(r) for r in rows]

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        return closed_form_moments(self, mean, cov, u)

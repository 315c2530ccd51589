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

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError
from beliefsim.models.base import freeze_noise

Array = NDArray[np.float64]


def _frozen(a: Array) -> Array:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class LinearMotion:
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

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        out: Array = x @ self.A.T + u @ self.B.T
        if w is not None:
            out = out + (1.0 if self.per_step else self.dt) * w
        return out

    def F_x(self, x: Array, u: Array) -> Array:
        if x.ndim == 1:
            return self.A
        return np.broadcast_to(self.A, x.shape[:-1] + self.A.shape)

    def F_w(self, x: Array, u: Array) -> Array:
        G: Array = self._G  # type: ignore[attr-defined]
        return np.broadcast_to(G, x.shape[:-1] + G.shape)

    def Q(self, x: Array, u: Array) -> Array:
        Q: Array = self._Q  # type: ignore[attr-defined]
        if x.ndim == 1:
            return Q
        return np.broadcast_to(Q, x.shape[:-1] + Q.shape)

    @property
    def Q_step(self) -> Array:
        """The per-step process covariance T^2 Sigma_w (state independent), (n, n)."""
        Q: Array = self._Q  # type: ignore[attr-defined]
        return Q

    def residual(self, a: Array, b: Array) -> Array:
        return a - b

    # ---- batches, one array per entry (beliefsim.entries)

    def f_entries(self, x: en.Vec, u: tuple[float, ...], w: en.Vec | None) -> en.Vec:
        """f for a batch: x (n entries), u the same in every run, w (n entries) or None."""
        A = en.const_mat(self.A)
        Bu = (self.B @ np.asarray(u, dtype=np.float64)).tolist()
        out = [en.add(a, float(b)) for a, b in zip(en.matvec(A, x), Bu, strict=True)]
        if w is not None:
            g = 1.0 if self.per_step else self.dt
            out = [en.add(o, en.mul(g, wi)) for o, wi in zip(out, w, strict=True)]
        return out

    def moments_entries(
        self, mean: en.Vec, P: en.Mat, u: tuple[float, ...]
    ) -> tuple[en.Vec, en.Mat]:
        """predict_moments for a batch: (A mu + B u, A P A^T + Q)."""
        P_new = P if self.A_is_identity else en.congruence(en.const_mat(self.A), P)
        return self.f_entries(mean, u, None), en.madd(P_new, en.const_mat(self.Q_step))

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        Q: Array = self._Q  # type: ignore[attr-defined]
        mu: Array = self.B.dot(u)
        if self.A_is_identity:
            # P + Q of two symmetric matrices is exactly symmetric: nothing to fix
            mu += mean
            P: Array = cov + Q
            return mu, P
        mu += self.A.dot(mean)
        P = self.A.dot(cov).dot(self.A.T)
        P += Q
        P += P.T
        P *= 0.5
        return mu, P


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
class DiffDrive:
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
        u_r = u[..., 0]
        u_l = u[..., 1]
        v = self.wheel_radius * 0.5 * (u_r + u_l)
        omega = (self.wheel_radius / self.wheelbase) * (u_r - u_l)
        return v, omega

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        if x.ndim == 1 and u.ndim == 1:  # the one-run hot path: scalar maths
            x0, y0, th0 = x.tolist()
            u_r, u_l = u.tolist()
            vs = self.wheel_radius * 0.5 * (u_r + u_l)
            om = (self.wheel_radius / self.wheelbase) * (u_r - u_l)
            if w is not None:
                vs += float(w[0])
                om += float(w[1])
            T = self.dt
            return np.array(
                [x0 + T * vs * math.cos(th0), y0 + T * vs * math.sin(th0), wrap(th0 + T * om)]
            )
        v, omega = self.speeds(u)
        if w is not None:
            v = v + w[..., 0]
            omega = omega + w[..., 1]
        th = x[..., 2]
        T = self.dt
        return np.stack(
            [x[..., 0] + T * v * np.cos(th), x[..., 1] + T * v * np.sin(th), wrap(th + T * omega)],
            axis=-1,
        )

    def F_x(self, x: Array, u: Array) -> Array:
        T = self.dt
        if x.ndim == 1 and u.ndim == 1:
            th0 = float(x[2])
            vs = self.wheel_radius * 0.5 * (float(u[0]) + float(u[1]))
            return np.array(
                [
                    [1.0, 0.0, -T * vs * math.sin(th0)],
                    [0.0, 1.0, T * vs * math.cos(th0)],
                    [0.0, 0.0, 1.0],
                ]
            )
        v, _ = self.speeds(u)
        th = x[..., 2]
        F = np.zeros((*np.broadcast_shapes(x.shape[:-1], np.shape(v)), 3, 3))
        F[..., 0, 0] = 1.0
        F[..., 1, 1] = 1.0
        F[..., 2, 2] = 1.0
        F[..., 0, 2] = -T * v * np.sin(th)
        F[..., 1, 2] = T * v * np.cos(th)
        return F

    def F_w(self, x: Array, u: Array) -> Array:
        T = self.dt
        if x.ndim == 1:
            th0 = float(x[2])
            return np.array([[T * math.cos(th0), 0.0], [T * math.sin(th0), 0.0], [0.0, T]])
        th = x[..., 2]
        W = np.zeros((*x.shape[:-1], 3, 2))
        W[..., 0, 0] = T * np.cos(th)
        W[..., 1, 0] = T * np.sin(th)
        W[..., 2, 1] = T
        return W

    def Q(self, x: Array, u: Array) -> Array:
        if x.ndim == 1:  # W Sigma W^T written out, W = [[T c, 0], [T s, 0], [0, T]]
            c = math.cos(float(x[2]))
            s = math.sin(float(x[2]))
            (a, b), (_, d) = self.noise_cov.tolist()
            T2 = self.dt * self.dt
            return np.array(
                [
                    [T2 * c * c * a, T2 * c * s * a, T2 * c * b],
                    [T2 * c * s * a, T2 * s * s * a, T2 * s * b],
                    [T2 * c * b, T2 * s * b, T2 * d],
                ]
            )
        W = self.F_w(x, u)
        Q: Array = W @ self.noise_cov @ W.swapaxes(-1, -2)
        return Q

    def residual(self, a: Array, b: Array) -> Array:
        d = a - b
        d[..., 2] = wrap(d[..., 2])
        return d

    # ---- batches, one array per entry (beliefsim.entries)

    def f_entries(self, x: en.Vec, u: tuple[float, ...], w: en.Vec | None) -> en.Vec:
        """f for a batch: x (3 entries), u the same in every run, w (2 entries) or None."""
        u_r, u_l = float(u[0]), float(u[1])
        vs: en.Entry = self.wheel_radius * 0.5 * (u_r + u_l)
        om: en.Entry = (self.wheel_radius / self.wheelbase) * (u_r - u_l)
        if w is not None:
            vs = vs + w[0]
            om = om + w[1]
        T = self.dt
        th = x[2]
        return [
            x[0] + T * vs * np.cos(th),
            x[1] + T * vs * np.sin(th),
            wrap(np.asarray(th + T * om)),
        ]

    def _moments(self, x: Any, y: Any, th: Any, c: Any, s: Any, P6: Any, u: Any) -> Any:
        """The closed-form EKF prior (diff_drive_prior), for floats (one run) or arrays (a
        batch). P6 is the upper triangle (p00, p01, p02, p11, p12, p22); c, s = cos, sin
        of theta.
        """
        u_r, u_l = float(u[0]), float(u[1])
        vs = self.wheel_radius * 0.5 * (u_r + u_l)
        om = (self.wheel_radius / self.wheelbase) * (u_r - u_l)
        (sv, svw), (_, sw) = self.noise_cov.tolist()
        p00, p01, p02, p11, p12, p22 = P6
        x1, y1, th1, n00, n01, n02, n11, n12, n22 = diff_drive_prior(
            x, y, th, c, s, p00, p01, p02, p11, p12, p22, self.dt, vs, om, sv, svw, sw
        )
        return (x1, y1, wrap(th1)), ((n00, n01, n02), (n01, n11, n12), (n02, n12, n22))

    def moments_entries(
        self, mean: en.Vec, P: en.Mat, u: tuple[float, ...]
    ) -> tuple[en.Vec, en.Mat]:
        """predict_moments for a batch: one vector op per term of the closed form."""
        th = np.asarray(mean[2])
        P6 = (P[0][0], P[0][1], P[0][2], P[1][1], P[1][2], P[2][2])
        mu, rows = self._moments(mean[0], mean[1], th, np.cos(th), np.sin(th), P6, u)
        return list(mu), [list(r) for r in rows]

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        # Scalars: a handful of multiply-adds instead of four small-matrix numpy calls.
        x0, y0, th0 = mean.tolist()
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = cov.tolist()
        P6 = (p00, p01, p02, p11, p12, p22)
        mu, rows = self._moments(x0, y0, th0, math.cos(th0), math.sin(th0), P6, u)
        return np.array(mu), np.array(rows)

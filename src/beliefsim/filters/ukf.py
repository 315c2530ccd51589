"""The unscented Kalman filter (scaled sigma points; Wan & van der Merwe), written once
on a stack of runs.

Predict augments the state with the process noise w ~ N(0, Sigma_w), so noise
that enters inside the nonlinearity (the differential drive's speed and turn
rate) is propagated by the unscented transform rather than linearised. Update
uses the prior's sigma points and additive measurement noise R.

Sigma points of N(m, P) in L dimensions: X_0 = m, X_{+-i} = m +- sqrt(L + lam) s_i,
with lam = alpha^2 (L + kappa) - L and s_i the columns of a square root S S^T = P
from the eigen-decomposition (so a singular P, such as P_0 = 0, is accepted).
Weights Wm_0 = lam / (L + lam), Wc_0 = Wm_0 + 1 - alpha^2 + beta,
Wm_i = Wc_i = 1 / (2 (L + lam)).

Angles: means are taken about the first sigma point, m = X_0 + sum_i Wm_i (X_i (-) X_0),
with (-) the model's residual (heading and bearing differences wrapped), which is
the weighted circular mean for the small spreads a filter has and exact on linear
models; every deviation is wrapped the same way.

One implementation: ``UKF.predict_stack`` and ``UKF.update_stack`` take the means
(N, n) and covariances (N, n, n) of N runs; ``UKF.predict`` and ``UKF.update`` (the
one-run ``Filter`` interface the runner calls) are the stack of one, and the numpy
Monte Carlo engine runs a chunk of runs through the same two functions
(``engine/stacked.py``). Every sum over sigma points is a ``np.matmul`` of each run's
own matrices, so run i of a stack gets the numbers it gets alone.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from beliefsim.angles import wrap_components
from beliefsim.filters.base import Array, Belief, PredictInfo, StackUpdate, UpdateInfo
from beliefsim.gaussian import cholesky_where, noise_factor, psd_sqrt, symmetrize
from beliefsim.models.base import MeasurementModel, MotionModel

#: Why an update was skipped when the innovation covariance has no Cholesky factor.
NOT_PD = "innovation covariance S is not positive definite"


class Weights(NamedTuple):
    """The weights of 2 L + 1 sigma points and their spread gamma = sqrt(L + lam)."""

    Wm: Array
    Wc: Array
    gamma: float


def sigma_weights(L: int, alpha: float, beta: float, kappa: float) -> Weights:
    """(Wm, Wc, gamma = sqrt(L + lam)) for 2 L + 1 points."""
    lam = alpha * alpha * (L + kappa) - L
    c = L + lam
    if not c > 0:
        raise ValueError(f"ukf: alpha^2 (L + kappa) must be positive, got {c}")
    Wm = np.full(2 * L + 1, 1.0 / (2.0 * c))
    Wc = Wm.copy()
    Wm[0] = lam / c
    Wc[0] = lam / c + 1.0 - alpha * alpha + beta
    return Weights(Wm, Wc, math.sqrt(c))


def sigma_points(mean: Array, S: Array, gamma: float) -> Array:
    """(N, 2 L + 1, L): each run's mean, mean + gamma S[:, i], mean - gamma S[:, i],
    from means (N, L) and square roots S (N, L, L)."""
    D = gamma * S.swapaxes(-1, -2)
    m = mean[:, None, :]
    return np.concatenate([m, m + D, m - D], axis=1)


def weighted_mean(points: Array, Wm: Array, residual: Any) -> Array:
    """(N, d): each run's mean of its points (N, P, d), taken about its first point
    with ``residual`` (the model's difference, angles wrapped)."""
    ref = points[:, 0]
    d = residual(points, np.broadcast_to(ref[:, None, :], points.shape).copy())
    out: Array = ref + np.matmul(Wm, d)
    return out


def spread(a: Array, Wc: Array, b: Array) -> Array:
    """(N, i, j): each run's sum_p Wc_p a_p b_p^T of deviations a (N, P, i), b (N, P, j)."""
    out: Array = np.matmul(a.swapaxes(-1, -2) * Wc, b)
    return out


def transform(
    mean: Array, cov: Array, u: Array, motion: MotionModel, w: Weights
) -> tuple[Array, Array, Array]:
    """The unscented transform of one motion step: the sigma points X (N, 2 L + 1, n + nw)
    of the state augmented with the process noise, their images Y = f(X) (N, 2 L + 1, n)
    and the predicted means (N, n), not wrapped. The predict and the unscented RTS
    smoother's cross-covariance share it."""
    N, n = mean.shape
    nw = motion.nw
    S = np.zeros((N, n + nw, n + nw))
    S[:, :n, :n] = psd_sqrt(cov)
    S[:, n:, n:] = noise_factor(motion.noise_cov)
    X = sigma_points(np.concatenate([mean, np.zeros((N, nw))], axis=1), S, w.gamma)
    Y = np.asarray(motion.f(X[..., :n], u, X[..., n:]), dtype=np.float64)
    return X, Y, weighted_mean(Y, w.Wm, motion.residual)


def deviations(Y: Array, mean: Array, residual: Any) -> Array:
    """Y (N, P, d) (-) each run's mean (N, d): the model's residual, angles wrapped."""
    out: Array = residual(Y, np.broadcast_to(mean[:, None, :], Y.shape).copy())
    return out


class UKF:
    """Unscented Kalman filter over any MotionModel and MeasurementModel."""

    name = "ukf"

    def __init__(self, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0) -> None:
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        self._w: dict[int, Weights] = {}

    def weights(self, L: int) -> Weights:
        """The weights of 2 L + 1 sigma points (computed once per L)."""
        if L not in self._w:
            self._w[L] = sigma_weights(L, self.alpha, self.beta, self.kappa)
        return self._w[L]

    # -- the implementation, on a stack of runs --------------------------------------

    def predict_stack(
        self, mean: Array, cov: Array, u: Array, motion: MotionModel
    ) -> tuple[Array, Array]:
        """Each run's prior: means (N, n) (angles wrapped) and covariances (N, n, n)."""
        w = self.weights(motion.n + motion.nw)
        _, Y, m = transform(mean, cov, u, motion, w)
        d = deviations(Y, m, motion.residual)
        wrap_components(m, motion.angular)
        return m, symmetrize(spread(d, w.Wc, d))

    def update_stack(
        self, mean: Array, cov: Array, z: Array, sensor: MeasurementModel, angular: tuple[bool, ...]
    ) -> StackUpdate:
        """Each run's posterior after its measurement z (N, m) of ``sensor``."""
        N, n = mean.shape
        w = self.weights(n)
        usable = ~np.broadcast_to(
            np.asarray(sensor.singular_entries([mean[:, i] for i in range(n)])), (N,)
        )
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            X = sigma_points(mean, psd_sqrt(cov), w.gamma)
            Z = np.asarray(sensor.h(X), dtype=np.float64)
            z_hat = weighted_mean(Z, w.Wm, sensor.residual)
            dz = deviations(Z, z_hat, sensor.residual)
            dx = X - mean[:, None, :]  # the state's deviations about the mean
            wrap_components(dx, angular)
            S = symmetrize(spread(dz, w.Wc, dz) + sensor.noise_cov)
            Pxz = spread(dx, w.Wc, dz)
            Lc, ok = cholesky_where(S)
            ok &= usable
            nu = sensor.residual(np.asarray(z, dtype=np.float64), z_hat)
            LcT = Lc.swapaxes(-1, -2)
            K = np.linalg.solve(LcT, np.linalg.solve(Lc, Pxz.swapaxes(-1, -2))).swapaxes(-1, -2)
            y = np.linalg.solve(Lc, nu[..., None])
            nis = np.matmul(y.swapaxes(-1, -2), y)[:, 0, 0]
            post = mean + np.matmul(K, nu[..., None])[..., 0]
            P = symmetrize(cov - K @ S @ K.swapaxes(-1, -2))
        wrap_components(post, angular)
        return StackUpdate.where(ok, (mean, cov), (post, P), z_hat, nu, S, K, nis)

    # -- one run: a stack of one (the Filter interface) ------------------------------

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        mean, cov = self.predict_stack(belief.mean[None], belief.cov[None], u, motion)
        return belief.evolve(mean[0], cov[0]), PredictInfo(motion, belief.mean, u)

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        reason = sensor.singularity(belief.mean)
        if reason is not None:
            return belief, UpdateInfo.skip(z, reason)
        z = np.asarray(z, dtype=np.float64)
        r = self.update_stack(belief.mean[None], belief.cov[None], z[None], sensor, belief.angular)
        return r.one(belief, z, NOT_PD)

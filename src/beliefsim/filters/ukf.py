"""The unscented Kalman filter (scaled sigma points; Wan & van der Merwe).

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
"""

from __future__ import annotations

import math

import numpy as np

from beliefsim.filters.base import Array, Belief, PredictInfo, UpdateInfo
from beliefsim.gaussian import noise_factor, psd_sqrt
from beliefsim.models.base import MeasurementModel, MotionModel


def sigma_weights(L: int, alpha: float, beta: float, kappa: float) -> tuple[Array, Array, float]:
    """(Wm, Wc, gamma = sqrt(L + lam)) for 2 L + 1 points."""
    lam = alpha * alpha * (L + kappa) - L
    c = L + lam
    if not c > 0:
        raise ValueError(f"ukf: alpha^2 (L + kappa) must be positive, got {c}")
    Wm = np.full(2 * L + 1, 1.0 / (2.0 * c))
    Wc = Wm.copy()
    Wm[0] = lam / c
    Wc[0] = lam / c + 1.0 - alpha * alpha + beta
    return Wm, Wc, math.sqrt(c)


def sigma_points(mean: Array, S: Array, gamma: float) -> Array:
    """(2 L + 1, L): mean, mean + gamma S[:, i], mean - gamma S[:, i]."""
    D = gamma * S.T
    return np.concatenate([mean[None, :], mean[None, :] + D, mean[None, :] - D])


def _mean(points: Array, Wm: Array, residual) -> Array:  # type: ignore[no-untyped-def]
    ref = points[0]
    d = residual(points, np.broadcast_to(ref, points.shape).copy())
    out: Array = ref + Wm @ d
    return out


class UKF:
    """Unscented Kalman filter over any MotionModel and MeasurementModel."""

    name = "ukf"

    def __init__(self, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0) -> None:
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)
        self._w: dict[int, tuple[Array, Array, float]] = {}

    def weights(self, L: int) -> tuple[Array, Array, float]:
        if L not in self._w:
            self._w[L] = sigma_weights(L, self.alpha, self.beta, self.kappa)
        return self._w[L]

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        n, nw = motion.n, motion.nw
        L = n + nw
        Wm, Wc, gamma = self.weights(L)
        S = np.zeros((L, L))
        S[:n, :n] = psd_sqrt(np.asarray(belief.cov))
        S[n:, n:] = noise_factor(motion.noise_cov)
        X = sigma_points(np.concatenate([belief.mean, np.zeros(nw)]), S, gamma)
        Y = motion.f(X[:, :n], u, X[:, n:])
        mean = _mean(Y, Wm, motion.residual)
        d = motion.residual(Y, np.broadcast_to(mean, Y.shape).copy())
        cov = (d.T * Wc) @ d
        cov = 0.5 * (cov + cov.T)
        return belief.evolve(mean, cov), PredictInfo(motion, belief.mean, u)

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        mu, P = belief.mean, belief.cov
        reason = sensor.singularity(mu)
        if reason is not None:
            return belief, UpdateInfo.skip(z, reason)
        n = len(mu)
        Wm, Wc, gamma = self.weights(n)
        X = sigma_points(np.asarray(mu), psd_sqrt(np.asarray(P)), gamma)
        Z = sensor.h(X)
        z_hat = _mean(Z, Wm, sensor.residual)
        dz = sensor.residual(Z, np.broadcast_to(z_hat, Z.shape).copy())
        dx = X - mu  # the state residual about the mean
        for i, a in enumerate(belief.angular):
            if a:
                dx[:, i] = (dx[:, i] + math.pi) % (2 * math.pi) - math.pi
        S = (dz.T * Wc) @ dz + sensor.noise_cov
        S = 0.5 * (S + S.T)
        Pxz = (dx.T * Wc) @ dz
        try:
            Lc = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return belief, UpdateInfo.skip(z, "innovation covariance S is not positive definite")
        nu = sensor.residual(np.asarray(z, dtype=np.float64), z_hat)
        K = np.linalg.solve(Lc.T, np.linalg.solve(Lc, Pxz.T)).T
        y = np.linalg.solve(Lc, nu)
        nis = float(y @ y)
        mean = mu + K @ nu
        cov = P - K @ S @ K.T
        cov = 0.5 * (cov + cov.T)
        return belief.evolve(mean, cov), UpdateInfo(z, z_hat, nu, S, K, nis)

"""The bootstrap particle filter (sequential importance resampling).

Particles are drawn from the prior N(mu_0, P_0) on the first predict, moved by
the motion model with process noise drawn from the filter's own stream (so it
never changes the truth), and weighted by the measurement likelihood in log
space: log w_i += -1/2 d_i^T R^-1 d_i, d_i = z (-) h(x_i), then normalised with
the log-sum-exp. When the effective sample size 1 / sum w_i^2 falls below
``resample_threshold`` * N, systematic resampling (one uniform draw) restores
equal weights. If every weight is zero or undefined (a measurement the particles
cannot explain at all), the weights are reset to uniform and the update records
that it did so (``note``): never a NaN.

The belief reported is the weighted mean (heading by the weighted circular mean,
atan2 of the weighted sines and cosines) and the weighted covariance of the
wrapped deviations. NIS uses the particles' predicted measurement: z_hat their
weighted (circular) mean, S their weighted spread plus R.
"""

from __future__ import annotations

import math

import numpy as np

from beliefsim.filters.base import Array, Belief, PredictInfo, UpdateInfo
from beliefsim.gaussian import noise_factor, psd_sqrt
from beliefsim.models.base import MeasurementModel, MotionModel

RECOVERED = "every particle weight was zero or undefined: weights reset to uniform"


def systematic_resample(w: Array, u0: float) -> np.ndarray:
    """Indices of N systematic draws from weights w (sum 1), offset u0 in [0, 1)."""
    N = len(w)
    positions = (u0 + np.arange(N)) / N
    c = np.cumsum(w)
    c[-1] = 1.0
    return np.minimum(np.searchsorted(c, positions, side="right"), N - 1)


def weighted_moments(X: Array, w: Array, angular: tuple[bool, ...]) -> tuple[Array, Array]:
    """Weighted mean (circular for angular components) and covariance of deviations."""
    mean = w @ X
    d = X - mean
    for i, a in enumerate(angular):
        if a:
            mean[i] = math.atan2(float(w @ np.sin(X[:, i])), float(w @ np.cos(X[:, i])))
            d[:, i] = (X[:, i] - mean[i] + math.pi) % (2 * math.pi) - math.pi
    cov = (d.T * w) @ d
    return mean, 0.5 * (cov + cov.T)


class PF:
    """Bootstrap particle filter; its randomness is the filter stream it is given."""

    name = "pf"

    def __init__(
        self,
        rng: np.random.Generator,
        particles: int = 1000,
        resample_threshold: float = 0.5,
        cloud: int = 200,
    ) -> None:
        self.rng = rng
        self.N = int(particles)
        self.threshold = float(resample_threshold)
        self.cloud = int(cloud)

    def _particles(self, belief: Belief) -> tuple[Array, Array]:
        if belief.particles is not None and belief.log_weights is not None:
            return belief.particles, belief.log_weights
        n = len(belief.mean)
        e = self.rng.standard_normal((self.N, n))
        X = np.asarray(belief.mean) + e @ psd_sqrt(np.asarray(belief.cov)).T
        return X, np.full(self.N, -math.log(self.N))

    def _belief(self, like: Belief, X: Array, logw: Array) -> Belief:
        w = np.exp(logw)
        mean, cov = weighted_moments(X, w, like.angular)
        X.setflags(write=False)
        logw.setflags(write=False)
        out = like.evolve(mean, cov)
        return out._replace(particles=X, log_weights=logw)

    def initialize(self, belief: Belief) -> Belief:
        """The prior as particles: N draws of N(mu_0, P_0) from the filter stream."""
        X, logw = self._particles(belief)
        return belief._replace(particles=X, log_weights=logw)

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        X, logw = self._particles(belief)
        W = self.rng.standard_normal((len(X), motion.nw)) @ noise_factor(motion.noise_cov).T
        Xn = np.asarray(motion.f(X, u, W), dtype=np.float64)
        return self._belief(belief, Xn, np.array(logw)), PredictInfo(motion, belief.mean, u)

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        reason = sensor.singularity(belief.mean)
        if reason is not None:
            return belief, UpdateInfo.skip(z, reason)
        X, logw = self._particles(belief)
        w = np.exp(logw)
        Z = sensor.h(X)
        z = np.asarray(z, dtype=np.float64)
        R = sensor.noise_cov
        # the predicted measurement of the particles: NIS
        z_hat, Sz = weighted_moments(Z, w, sensor.angular)
        S = Sz + R
        nu = sensor.residual(z, z_hat)
        try:
            Ls = np.linalg.cholesky(0.5 * (S + S.T))
            y = np.linalg.solve(Ls, nu)
            nis = float(y @ y)
        except np.linalg.LinAlgError:
            nis = math.nan
        d = sensor.residual(np.broadcast_to(z, Z.shape).copy(), Z)
        Lr = np.linalg.cholesky(R)
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            r = np.linalg.solve(Lr, d.T)
            loglik = -0.5 * np.sum(r * r, axis=0)
            new = logw + loglik
            top = float(np.max(new))
            note = None
            if not math.isfinite(top):
                new = np.full(len(X), -math.log(len(X)))
                note = RECOVERED
            else:
                new = new - (top + math.log(float(np.sum(np.exp(new - top)))))
                new = np.where(np.isfinite(new), new, -np.inf)
        w = np.exp(new)
        ess = 1.0 / float(np.sum(w * w))
        if ess < self.threshold * len(X):
            idx = systematic_resample(w, float(self.rng.random()))
            X = X[idx]
            new = np.full(len(X), -math.log(len(X)))
        out = self._belief(belief, np.array(X), np.array(new))
        info = UpdateInfo(z, z_hat, nu, S, None, nis, note=note)
        return out, info

"""The bootstrap particle filter (sequential importance resampling), written once on a
stack of runs.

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

One implementation: ``PF.predict_stack``, ``PF.update_stack`` and ``moments`` take
the particles (N runs, P particles, n) and log-weights (N, P) of N runs, each run
with its own filter stream (``rngs``, drawn in the one-run order: a run's particles
are the same bits alone or in a stack); ``PF.predict`` and ``PF.update`` (the
one-run ``Filter`` interface) are the stack of one, and the numpy Monte Carlo engine
runs a chunk through the same functions (``engine/stacked.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap, wrap_components
from beliefsim.filters.base import Array, Belief, PredictInfo, UpdateInfo
from beliefsim.gaussian import cholesky_where, noise_factor, psd_sqrt, symmetrize
from beliefsim.models.base import MeasurementModel, MotionModel

RECOVERED = "every particle weight was zero or undefined: weights reset to uniform"


def systematic_resample(w: Array, u0: float) -> NDArray[np.intp]:
    """Indices of N systematic draws from weights w (sum 1), offset u0 in [0, 1)."""
    N = len(w)
    positions = (u0 + np.arange(N)) / N
    c = np.cumsum(w)
    c[-1] = 1.0
    out: NDArray[np.intp] = np.minimum(np.searchsorted(c, positions, side="right"), N - 1)
    return out


def moments(X: Array, w: Array, angular: Sequence[bool]) -> tuple[Array, Array]:
    """Each run's weighted mean (N, n) (circular for angular components, wrapped) and
    weighted covariance (N, n, n) of the wrapped deviations, of X (N, P, n), w (N, P)."""
    wr = w[:, None, :]  # (N, 1, P): the sums over particles are each run's matrix products
    mean: Array = np.matmul(wr, X)[:, 0, :]
    for i, a in enumerate(angular):
        if a:
            th = X[..., i]
            s = np.matmul(wr, np.sin(th)[..., None])[:, 0, 0]
            c = np.matmul(wr, np.cos(th)[..., None])[:, 0, 0]
            mean[:, i] = wrap(np.arctan2(s, c))
    d = X - mean[:, None, :]
    wrap_components(d, angular)
    cov = np.matmul((d * w[..., None]).swapaxes(1, 2), d)
    return mean, symmetrize(cov)


class Weighed(NamedTuple):
    """What an update of a stack did, per run: the new particles and log-weights, the
    particles' predicted measurement z_hat (N, m) and innovation nu, S = their spread
    + R, the NIS (NaN where S has no Cholesky factor), and which runs had every weight
    zero or undefined (``recovered``: reset to uniform)."""

    X: Array
    logw: Array
    z_hat: Array
    nu: Array
    S: Array
    nis: Array
    recovered: NDArray[np.bool_]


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

    # -- the implementation, on a stack of runs --------------------------------------

    def initial_stack(
        self, mean: Array, cov: Array, rngs: Sequence[np.random.Generator]
    ) -> tuple[Array, Array]:
        """Each run's prior as particles (N, P, n), N(mean, cov) drawn from its own
        stream, and uniform log-weights (N, P)."""
        L0 = psd_sqrt(np.asarray(cov)).T
        X = np.empty((len(rngs), self.N, len(mean)))
        for r, g in enumerate(rngs):
            X[r] = np.asarray(mean) + g.standard_normal((self.N, len(mean))) @ L0
        return X, np.full((len(rngs), self.N), -math.log(self.N))

    def predict_stack(
        self, X: Array, u: Array, motion: MotionModel, rngs: Sequence[np.random.Generator]
    ) -> Array:
        """Each run's particles moved by f with process noise from its own stream."""
        N, P, nw = X.shape[0], X.shape[1], motion.nw
        Lw = noise_factor(motion.noise_cov).T
        W = np.empty((N, P, nw))
        for r, g in enumerate(rngs):
            W[r] = g.standard_normal((P, nw)) @ Lw
        return np.asarray(motion.f(X, u, W), dtype=np.float64)

    def update_stack(
        self,
        X: Array,
        logw: Array,
        z: Array,
        sensor: MeasurementModel,
        rngs: Sequence[np.random.Generator],
        usable: NDArray[np.bool_],
    ) -> Weighed:
        """Each usable run's particles reweighed by its measurement z (N, m) and
        resampled (its own stream's uniform) where the ESS falls below the threshold;
        a run not ``usable`` keeps its particles and weights and draws nothing."""
        N, P = X.shape[:2]
        w = np.exp(logw)
        Z = np.asarray(sensor.h(X), dtype=np.float64)  # (N, P, m)
        R = sensor.noise_cov
        z_hat, Sz = moments(Z, w, sensor.angular)
        S = Sz + R
        nu = sensor.residual(z, z_hat)
        Ls, ok = cholesky_where(symmetrize(S))
        y = np.linalg.solve(Ls, nu[..., None])
        nis = np.where(ok, np.matmul(y.swapaxes(-1, -2), y)[:, 0, 0], math.nan)
        d = sensor.residual(np.broadcast_to(z[:, None, :], Z.shape).copy(), Z)
        m = Z.shape[-1]
        recovered = np.zeros(N, dtype=bool)
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            r = np.linalg.solve(np.linalg.cholesky(R), d.reshape(N * P, m).T).T.reshape(N, P, m)
            new = logw + -0.5 * np.sum(r * r, axis=2)
            top = np.max(new, axis=1)
            for i in range(N):  # each run's log-sum-exp
                t = float(top[i])
                if math.isfinite(t):
                    new[i] = new[i] - (t + math.log(float(np.sum(np.exp(new[i] - t)))))
                    new[i] = np.where(np.isfinite(new[i]), new[i], -np.inf)
                else:  # no particle explains z: uniform weights
                    new[i] = -math.log(P)
                    recovered[i] = True
        w = np.exp(new)
        ess = 1.0 / np.sum(w * w, axis=1)
        X = np.array(X)
        for i in np.flatnonzero(usable & (ess < self.threshold * P)).tolist():
            X[i] = X[i][systematic_resample(w[i], float(rngs[i].random()))]
            new[i] = -math.log(P)
        return Weighed(
            X=X,
            logw=np.where(usable[:, None], new, logw),
            z_hat=z_hat,
            nu=nu,
            S=S,
            nis=np.where(usable, nis, math.nan),
            recovered=recovered & usable,
        )

    # -- one run: a stack of one (the Filter interface) ------------------------------

    def _particles(self, belief: Belief) -> tuple[Array, Array]:
        if belief.particles is not None and belief.log_weights is not None:
            return belief.particles[None], belief.log_weights[None]
        return self.initial_stack(belief.mean, belief.cov, [self.rng])

    def _belief(self, like: Belief, X: Array, logw: Array) -> Belief:
        mean, cov = moments(X, np.exp(logw), like.angular)
        Xr, lw = X[0], logw[0]
        Xr.setflags(write=False)
        lw.setflags(write=False)
        out = like.evolve(mean[0], cov[0])
        return out._replace(particles=Xr, log_weights=lw)

    def initialize(self, belief: Belief) -> Belief:
        """The prior as particles: N draws of N(mu_0, P_0) from the filter stream."""
        X, logw = self._particles(belief)
        return belief._replace(particles=X[0], log_weights=logw[0])

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        X, logw = self._particles(belief)
        Xn = self.predict_stack(X, u, motion, [self.rng])
        return self._belief(belief, Xn, np.array(logw)), PredictInfo(motion, belief.mean, u)

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        reason = sensor.singularity(belief.mean)
        if reason is not None:
            return belief, UpdateInfo.skip(z, reason)
        X, logw = self._particles(belief)
        z = np.asarray(z, dtype=np.float64)
        r = self.update_stack(X, logw, z[None], sensor, [self.rng], np.ones(1, dtype=bool))
        out = self._belief(belief, r.X, r.logw)
        note = RECOVERED if r.recovered[0] else None
        return out, UpdateInfo(z, r.z_hat[0], r.nu[0], r.S[0], None, float(r.nis[0]), note=note)

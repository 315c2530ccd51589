"""The UKF over a chunk of runs at once: every run's sigma points stacked, (N, 2L+1, L).

The same filter as ``filters/ukf.py`` (scaled sigma points, the state augmented
with the process noise at predict, additive R at update, means about the first
sigma point with wrapped deviations, P+ = P- - K S K^T), with the same model
functions (``motion.f``, ``sensor.h`` and their residuals take any leading
shape) and the same square root (``gaussian.psd_sqrt``, an eigen-decomposition,
batched): each run's numbers equal its one-run ``beliefsim run`` to rounding
(tested to 1e-10). What a batch changes is only that numpy loops over runs in
compiled code instead of Python: per run-step a few microseconds instead of
about ninety.

The truth and measurements come from the batched engine's draws (the one-run
path's streams), the statistics from ``stats_from_runs``, as for the one-run
path, so Monte Carlo treats the UKF like every other filter.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap
from beliefsim.engine.chunks import ChunkStats
from beliefsim.engine.draws import Workspace
from beliefsim.engine.stacked import run_chunk_stacked
from beliefsim.filters.ukf import sigma_weights
from beliefsim.gaussian import noise_factor, psd_sqrt
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.scenarios.values import Scenario

Array = NDArray[np.float64]


def _sigma(mean: Array, S: Array, gamma: float) -> Array:
    """(N, 2L+1, L): each run's mean, mean + gamma S[:, i], mean - gamma S[:, i]."""
    D = gamma * S.swapaxes(-1, -2)
    m = mean[:, None, :]
    return np.concatenate([m, m + D, m - D], axis=1)


def _wrap_deviations(x: Array, angular: tuple[bool, ...]) -> None:
    """Angular components of deviations x (..., n) to [-pi, pi) in place, by the formula
    the one-run UKF uses for them."""
    for i, a in enumerate(angular):
        if a:
            x[..., i] = (x[..., i] + math.pi) % (2 * math.pi) - math.pi


def _wrap_means(x: Array, angular: tuple[bool, ...]) -> None:
    """Angular components of means x (N, n) wrapped in place, as Belief.evolve does."""
    for i, a in enumerate(angular):
        if a:
            x[:, i] = wrap(x[:, i])


def _weighted_mean(points: Array, Wm: Array, residual) -> Array:  # type: ignore[no-untyped-def]
    ref = points[:, 0]
    d = residual(points, np.broadcast_to(ref[:, None, :], points.shape).copy())
    out: Array = ref + np.einsum("p,npi->ni", Wm, d)
    return out


class BatchUKF:
    """One chunk's UKF state: means (N, n) and covariances (N, n, n)."""

    def __init__(self, scenario: Scenario, N: int) -> None:
        self.motion: MotionModel = scenario.filter_motion()
        p = scenario.filter_params
        self.alpha, self.beta, self.kappa = p["alpha"], p["beta"], p["kappa"]
        n, nw = self.motion.n, self.motion.nw
        self.n, self.nw = n, nw
        self.w_predict = sigma_weights(n + nw, self.alpha, self.beta, self.kappa)
        self.w_update = sigma_weights(n, self.alpha, self.beta, self.kappa)
        self.Sw = noise_factor(self.motion.noise_cov)
        self.angular = self.motion.angular
        self.mean: Array = np.tile(scenario.initial_mean(), (N, 1))
        self.cov: Array = np.tile(scenario.initial_covariance(), (N, 1, 1))

    def predict(self, u: Array) -> None:
        n, nw, N = self.n, self.nw, len(self.mean)
        Wm, Wc, gamma = self.w_predict
        S = np.zeros((N, n + nw, n + nw))
        S[:, :n, :n] = psd_sqrt(self.cov)
        S[:, n:, n:] = self.Sw
        X = _sigma(np.concatenate([self.mean, np.zeros((N, nw))], axis=1), S, gamma)
        Y = self.motion.f(X[..., :n], u, X[..., n:])
        mean = _weighted_mean(Y, Wm, self.motion.residual)
        d = self.motion.residual(Y, np.broadcast_to(mean[:, None, :], Y.shape).copy())
        cov = np.einsum("npi,p,npj->nij", d, Wc, d)
        _wrap_means(mean, self.angular)
        self.mean, self.cov = mean, 0.5 * (cov + cov.swapaxes(-1, -2))

    def update(
        self,
        z: Array,
        sensor: MeasurementModel,
        seen: NDArray[np.bool_] | None = None,
        gate: float = math.inf,
    ) -> Array:
        """Apply each run's measurement z (N, m); returns each run's NIS (NaN: skipped).
        ``seen``: which runs saw the landmark (a sensor with max_range); the others skip.
        A run whose NIS is above ``gate`` keeps its prior (rejected: NaN too)."""
        mu, P = self.mean, self.cov
        N = len(mu)
        Wm, Wc, gamma = self.w_update
        X = _sigma(mu, psd_sqrt(P), gamma)
        Z = sensor.h(X)
        z_hat = _weighted_mean(Z, Wm, sensor.residual)
        dz = sensor.residual(Z, np.broadcast_to(z_hat[:, None, :], Z.shape).copy())
        dx = X - mu[:, None, :]
        _wrap_deviations(dx, self.angular)
        Sm = np.einsum("npi,p,npj->nij", dz, Wc, dz) + sensor.noise_cov
        Sm = 0.5 * (Sm + Sm.swapaxes(-1, -2))
        Pxz = np.einsum("npi,p,npj->nij", dx, Wc, dz)
        skip = np.broadcast_to(
            np.asarray(sensor.singular_entries([mu[:, i] for i in range(self.n)])), (N,)
        ).copy()
        if seen is not None:
            skip |= ~seen
        Lc = np.zeros_like(Sm)
        try:
            Lc[:] = np.linalg.cholesky(Sm)
        except np.linalg.LinAlgError:  # some run's S is not positive definite: skip it
            for r in range(N):
                try:
                    Lc[r] = np.linalg.cholesky(Sm[r])
                except np.linalg.LinAlgError:
                    skip[r] = True
                    Lc[r] = np.eye(len(Sm[r]))
        nu = sensor.residual(np.asarray(z, dtype=np.float64), z_hat)
        LcT = Lc.swapaxes(-1, -2)
        K = np.linalg.solve(LcT, np.linalg.solve(Lc, Pxz.swapaxes(-1, -2))).swapaxes(-1, -2)
        y = np.linalg.solve(Lc, nu[..., None])[..., 0]
        nis = np.einsum("ni,ni->n", y, y)
        mean = mu + np.einsum("nij,nj->ni", K, nu)
        cov = P - np.einsum("nij,njk,nlk->nil", K, Sm, K)
        cov = 0.5 * (cov + cov.swapaxes(-1, -2))
        _wrap_means(mean, self.angular)
        skip |= nis > gate  # rejected by the gate: the prior, as the runner restores it
        keep = skip[:, None]
        self.mean = np.where(keep, mu, mean)
        self.cov = np.where(keep[:, :, None], P, cov)
        return np.where(skip, math.nan, nis)


def run_chunk_ukf(
    scenario: Scenario,
    seeds: NDArray[np.uint64],
    first_run: int = 0,
    keep: bool = False,
    work: Workspace | None = None,
) -> ChunkStats:
    """The statistics of a chunk of UKF runs, filtered together (equal to run by run)."""
    return run_chunk_stacked(
        scenario, seeds, first_run, keep, work, lambda s: BatchUKF(scenario, len(s)), len(seeds)
    )

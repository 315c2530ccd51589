"""The particle filter over a chunk of runs at once: every run's particles stacked,
(runs, particles, n).

The same filter as ``filters/pf.py`` (the bootstrap filter: prior draws, process
noise from the filter's own stream, log-space weights normalised by the
log-sum-exp, systematic resampling below the effective-sample-size threshold,
uniform weights where none is finite), fed from each run's own filter stream in
the one-run order: the particles and weights of every run are the one-run
path's, bit for bit. What the batch changes is the reported moments (weighted
means and covariances summed by einsum, not by a matrix-vector product per run),
which agree with ``beliefsim run`` to rounding (tested), and that numpy loops over
runs in compiled code: the motion model, the sensor, the weights and the moments
are whole-batch operations. Each run draws its own normals (one call per run and
step, as the one-run filter does) and resamples by itself when its ESS is low.

Monte Carlo treats the PF like the UKF: truth and measurements from the engine's
draws, statistics from ``stats_from_runs``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap
from beliefsim.engine.chunks import ChunkStats
from beliefsim.engine.draws import Workspace
from beliefsim.engine.stacked import run_chunk_stacked
from beliefsim.filters.pf import systematic_resample
from beliefsim.gaussian import noise_factor, psd_sqrt
from beliefsim.models.base import MeasurementModel
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.streams import make_streams

Array = NDArray[np.float64]

#: Particles held at once (runs x particles): a sub-batch's arrays stay near 100 MB.
PARTICLES_AT_ONCE = 1 << 18


def moments(X: Array, w: Array, angular: tuple[bool, ...]) -> tuple[Array, Array]:
    """``filters.pf.weighted_moments`` of every run: X (N, P, n), w (N, P)."""
    wr = w[:, None, :]  # (N, 1, P): the sums over particles are batched matrix products
    mean: Array = np.matmul(wr, X)[:, 0, :]
    d = X - mean[:, None, :]
    for i, a in enumerate(angular):
        if a:
            th = X[..., i]
            s = np.matmul(wr, np.sin(th)[..., None])[:, 0, 0]
            c = np.matmul(wr, np.cos(th)[..., None])[:, 0, 0]
            mean[:, i] = np.arctan2(s, c)
            d[..., i] = (th - mean[:, None, i] + math.pi) % (2 * math.pi) - math.pi
    cov = np.matmul((d * w[..., None]).swapaxes(1, 2), d)
    return mean, 0.5 * (cov + cov.swapaxes(-1, -2))


class BatchPF:
    """One sub-batch's particle filters: particles (N, P, n) and log-weights (N, P)."""

    def __init__(self, scenario: Scenario, seeds: NDArray[np.uint64]) -> None:
        self.motion = scenario.filter_motion()
        p = scenario.filter_params
        self.P = int(p["particles"])
        self.threshold = float(p["resample_threshold"])
        S = len(scenario.sensors)
        self.rngs = [make_streams(int(s), S).filter for s in seeds]
        self.angular = self.motion.angular
        n, N, P = self.motion.n, len(seeds), self.P
        m0 = scenario.initial_mean()
        P0 = scenario.initial_covariance()
        L0 = psd_sqrt(P0).T
        self.X = np.empty((N, P, n))
        for r, g in enumerate(self.rngs):  # PF.initialize: the prior's particles
            self.X[r] = m0 + g.standard_normal((P, n)) @ L0
        self.logw = np.full((N, P), -math.log(P))
        self.mean: Array = np.tile(m0, (N, 1))
        self.cov: Array = np.tile(P0, (N, 1, 1))
        self.Lw = noise_factor(self.motion.noise_cov).T

    def _report(self) -> None:
        mean, cov = moments(self.X, np.exp(self.logw), self.angular)
        for i, a in enumerate(self.angular):
            if a:
                mean[:, i] = wrap(mean[:, i])
        self.mean, self.cov = mean, cov

    def predict(self, u: Array) -> None:
        N, P, nw = len(self.X), self.P, self.motion.nw
        W = np.empty((N, P, nw))
        for r, g in enumerate(self.rngs):
            W[r] = g.standard_normal((P, nw)) @ self.Lw
        self.X = np.asarray(self.motion.f(self.X, u, W), dtype=np.float64)
        self._report()

    def update(
        self,
        z: Array,
        sensor: MeasurementModel,
        seen: NDArray[np.bool_] | None = None,
        gate: float = math.inf,
    ) -> Array:
        """Each run's measurement z (N, m); returns each run's NIS (NaN: skipped or S
        not positive definite, as the one-run PF records it). ``seen``: which runs saw
        the landmark (a sensor with max_range); the others skip. A run whose NIS is
        above ``gate`` goes back to its prior particles after the update (its filter
        stream has moved on, as the runner's PF has): rejected, NaN."""
        before = (self.X.copy(), self.logw, self.mean, self.cov) if gate < math.inf else None
        nis = self._update(z, sensor, seen)
        if before is not None:
            rej = nis > gate
            self.X[rej] = before[0][rej]
            self.logw = np.where(rej[:, None], before[1], self.logw)
            self.mean = np.where(rej[:, None], before[2], self.mean)
            self.cov = np.where(rej[:, None, None], before[3], self.cov)
            nis = np.where(rej, math.nan, nis)
        return nis

    def _update(self, z: Array, sensor: MeasurementModel, seen: NDArray[np.bool_] | None) -> Array:
        N, P = self.X.shape[:2]
        mu = self.mean
        skip = np.broadcast_to(
            np.asarray(sensor.singular_entries([mu[:, i] for i in range(mu.shape[1])])), (N,)
        )
        if seen is not None:
            skip = skip | ~seen
        w = np.exp(self.logw)
        Z = sensor.h(self.X)  # (N, P, m)
        R = sensor.noise_cov
        z_hat, Sz = moments(Z, w, sensor.angular)
        S = Sz + R
        nu = sensor.residual(z, z_hat)
        nis = np.full(N, math.nan)
        for r in range(N):
            try:
                y = np.linalg.solve(np.linalg.cholesky(0.5 * (S[r] + S[r].T)), nu[r])
                nis[r] = float(y @ y)
            except np.linalg.LinAlgError:
                pass
        d = sensor.residual(np.broadcast_to(z[:, None, :], Z.shape).copy(), Z)
        Lr = np.linalg.cholesky(R)
        m = Z.shape[-1]
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            rr = np.linalg.solve(Lr, d.reshape(N * P, m).T).T.reshape(N, P, m)
            new = self.logw + -0.5 * np.sum(rr * rr, axis=2)
            top = np.max(new, axis=1)
            for r in range(N):  # the log-sum-exp per run, by the one-run PF's own calls
                t = float(top[r])
                if math.isfinite(t):
                    new[r] = new[r] - (t + math.log(float(np.sum(np.exp(new[r] - t)))))
                    new[r] = np.where(np.isfinite(new[r]), new[r], -np.inf)
                else:  # no particle explains z: uniform weights (the one-run note)
                    new[r] = -math.log(P)
        w = np.exp(new)
        ess = 1.0 / np.sum(w * w, axis=1)
        X = self.X
        for r in np.flatnonzero(~skip & (ess < self.threshold * P)).tolist():
            idx = systematic_resample(w[r], float(self.rngs[r].random()))
            X[r] = X[r][idx]
            new[r] = -math.log(P)
        keep = skip[:, None]
        self.logw = np.where(keep, self.logw, new)
        self._report_where(~skip)
        return np.where(skip, math.nan, nis)

    def _report_where(self, moved: NDArray[np.bool_]) -> None:
        mean, cov = self.mean, self.cov
        self._report()
        self.mean = np.where(moved[:, None], self.mean, mean)
        self.cov = np.where(moved[:, None, None], self.cov, cov)


def run_chunk_pf(
    scenario: Scenario,
    seeds: NDArray[np.uint64],
    first_run: int = 0,
    keep: bool = False,
    work: Workspace | None = None,
) -> ChunkStats:
    """The statistics of a chunk of PF runs, filtered together a sub-batch at a time."""
    at_once = PARTICLES_AT_ONCE // int(scenario.filter_params["particles"])
    return run_chunk_stacked(
        scenario, seeds, first_run, keep, work, lambda s: BatchPF(scenario, s), at_once
    )

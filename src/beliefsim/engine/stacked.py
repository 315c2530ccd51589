"""The loop over time of the filters whose state is a stack of runs (the UKF, the PF):
truth and measurements from the engine's draws, the filter's own stack functions
(``filters/ukf.py``, ``filters/pf.py``: the same code ``beliefsim run`` calls with a
stack of one), the statistics every path forms the same way (``chunks.PerRun``).

What this file adds to a filter is only the engine's bookkeeping: the runs that did
not see a landmark (``max_range``) or whose measurement the sensor's gate rejects
keep their prior, as the runner keeps it for one run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from beliefsim.engine.batch import gate_bounds, simulate_chunk
from beliefsim.engine.chunks import ChunkStats, PerRun
from beliefsim.engine.draws import Workspace, draw_chunk
from beliefsim.filters.pf import PF, moments
from beliefsim.filters.ukf import UKF
from beliefsim.metrics import nees as nees_metric
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.streams import make_streams

Array = NDArray[np.float64]

#: Particles held at once (runs x particles): a sub-batch's arrays stay near 100 MB.
PARTICLES_AT_ONCE = 1 << 18


class Stacked(Protocol):
    """A batch of one filter: each run's mean (N, n) and covariance (N, n, n)."""

    motion: MotionModel

    @property
    def mean(self) -> Array: ...
    @property
    def cov(self) -> Array: ...
    def predict(self, u: Array) -> None: ...

    def update(
        self, z: Array, sensor: MeasurementModel, seen: NDArray[np.bool_] | None, gate: float
    ) -> Array: ...


def _kept(
    applied: NDArray[np.bool_], nis: Array, seen: NDArray[np.bool_] | None, gate: float
) -> NDArray[np.bool_]:
    """Which runs keep an update: applied, in view, and not above the gate (NaN is not)."""
    keep = applied & ~(nis > gate)
    return keep if seen is None else keep & seen


class UKFStack:
    """A chunk of UKF runs: means (N, n) and covariances (N, n, n)."""

    def __init__(self, scenario: Scenario, N: int) -> None:
        p = scenario.filter_params
        self.filt = UKF(alpha=p["alpha"], beta=p["beta"], kappa=p["kappa"])
        self.motion: MotionModel = scenario.filter_motion()
        self.angular = self.motion.angular
        self.mean: Array = np.tile(scenario.initial_mean(), (N, 1))
        self.cov: Array = np.tile(scenario.initial_covariance(), (N, 1, 1))

    def predict(self, u: Array) -> None:
        self.mean, self.cov = self.filt.predict_stack(self.mean, self.cov, u, self.motion)

    def update(
        self,
        z: Array,
        sensor: MeasurementModel,
        seen: NDArray[np.bool_] | None = None,
        gate: float = math.inf,
    ) -> Array:
        """Each run's measurement z (N, m); returns each run's NIS (NaN: skipped, out of
        view or rejected by the gate, all of which keep the prior)."""
        r = self.filt.update_stack(self.mean, self.cov, z, sensor, self.angular)
        keep = _kept(r.applied, r.nis, seen, gate)
        self.mean = np.where(keep[:, None], r.mean, self.mean)
        self.cov = np.where(keep[:, None, None], r.cov, self.cov)
        return np.where(keep, r.nis, math.nan)


class PFStack:
    """A sub-batch of PF runs: particles (N, P, n), log-weights (N, P), each run's own
    filter stream, and the moments the statistics read."""

    def __init__(self, scenario: Scenario, seeds: NDArray[np.uint64]) -> None:
        p = scenario.filter_params
        S = len(scenario.sensors)
        self.rngs = [make_streams(int(s), S).filter for s in seeds]
        self.filt = PF(self.rngs[0], int(p["particles"]), float(p["resample_threshold"]))
        self.motion: MotionModel = scenario.filter_motion()
        self.angular = self.motion.angular
        m0, P0 = scenario.initial_mean(), scenario.initial_covariance()
        self.X, self.logw = self.filt.initial_stack(m0, P0, self.rngs)
        self.mean: Array = np.tile(m0, (len(seeds), 1))
        self.cov: Array = np.tile(P0, (len(seeds), 1, 1))

    def predict(self, u: Array) -> None:
        self.X = self.filt.predict_stack(self.X, u, self.motion, self.rngs)
        self.mean, self.cov = moments(self.X, np.exp(self.logw), self.angular)

    def update(
        self,
        z: Array,
        sensor: MeasurementModel,
        seen: NDArray[np.bool_] | None = None,
        gate: float = math.inf,
    ) -> Array:
        """Each run's measurement z (N, m); returns each run's NIS (NaN: skipped or S
        not positive definite, as the one-run PF records it). A run out of view draws
        nothing; one whose NIS is above ``gate`` goes back to its prior particles (its
        filter stream has moved on, as the runner's PF has)."""
        mu = self.mean
        N = len(mu)
        usable = ~np.broadcast_to(
            np.asarray(sensor.singular_entries([mu[:, i] for i in range(mu.shape[1])])), (N,)
        )
        if seen is not None:
            usable = usable & seen
        r = self.filt.update_stack(self.X, self.logw, z, sensor, self.rngs, usable)
        keep = _kept(usable, r.nis, None, gate)
        self.X = np.where(keep[:, None, None], r.X, self.X)
        self.logw = np.where(keep[:, None], r.logw, self.logw)
        mean, cov = moments(self.X, np.exp(self.logw), self.angular)
        self.mean = np.where(keep[:, None], mean, self.mean)
        self.cov = np.where(keep[:, None, None], cov, self.cov)
        return np.where(keep, r.nis, math.nan)


def make_stack(scenario: Scenario) -> tuple[Callable[[NDArray[np.uint64]], Stacked], int]:
    """The stack of the scenario's filter for a chunk's seeds, and how many runs it may
    hold at once (a bound on memory: a PF's particles)."""
    if scenario.slam_sensor is not None:
        from beliefsim.engine.slam_stack import SlamStack

        return (lambda s: SlamStack(scenario, len(s))), 1 << 62
    if scenario.filter.type == "pf":
        at_once = PARTICLES_AT_ONCE // int(scenario.filter_params["particles"])
        return (lambda s: PFStack(scenario, s)), at_once
    return (lambda s: UKFStack(scenario, len(s))), 1 << 62


def run_chunk_stacked(
    scenario: Scenario,
    seeds: NDArray[np.uint64],
    first_run: int = 0,
    keep: bool = False,
    work: Workspace | None = None,
) -> ChunkStats:
    """The statistics of a chunk of UKF or PF runs, filtered together (``make_stack``'s
    sub-batches at a time), equal to the runs one by one."""
    make, at_once = make_stack(scenario)
    truth = simulate_chunk(scenario, draw_chunk(scenario, seeds, work), work)
    models = scenario.filter_models()
    gates = gate_bounds(scenario)
    K, N = scenario.steps, len(seeds)
    heading = scenario.pose
    due: dict[int, list[tuple[int, int]]] = {}
    for j, ks in enumerate(truth.steps):
        for i, k in enumerate(ks.tolist()):
            due.setdefault(k, []).append((j, i))
    slam = scenario.slam_sensor is not None
    per = PerRun.empty(N, K, sum(len(ks) for ks in truth.steps), len(scenario.state_names), keep,
                       slam)  # fmt: skip
    nees, nis, sq_pos, sq_head, kept = per.nees, per.nis, per.sq_pos, per.sq_head, per.kept
    us = scenario.controls()  # (K, p): a schedule's inputs, or the held ones
    for a in range(0, N, max(1, at_once)):
        b = min(N, a + max(1, at_once))
        flt = make(seeds[a:b])

        def step_end(k: int, flt: Stacked = flt, a: int = a, b: int = b) -> None:
            x = truth.x[k][:, a:b].T  # (runs, n)
            e = flt.motion.residual(x, flt.mean)
            nees[a:b, k] = nees_metric(e, flt.cov)
            sq_pos[a:b, k] = e[:, 0] ** 2 + e[:, 1] ** 2
            if heading:
                sq_head[a:b, k] = e[:, 2] ** 2
            if keep:
                kept["mean"][a:b, k], kept["cov"][a:b, k] = flt.mean, flt.cov
                kept["truth"][a:b, k] = x
            if slam:
                assert per.map is not None
                for arr, v in zip(per.map, flt.map_errors(x), strict=True):  # type: ignore[attr-defined]
                    arr[a:b, k] = v

        step_end(0)
        col = 0
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for k in range(1, K + 1):
                flt.predict(us[k - 1])
                for j, i in due.get(k, ()):
                    sensor, seen = truth.row(models, j, i)
                    vis = None if seen is None else seen[a:b]
                    z = truth.z[j][i][:, a:b].T
                    if slam:  # the landmark's slot, and whether it is the map's sensor
                        lm = i % max(1, len(models[j]))
                        nis[a:b, col] = flt.update(z, sensor, vis, gates[j], j, lm)  # type: ignore[call-arg]
                    else:
                        nis[a:b, col] = flt.update(z, sensor, vis, gates[j])
                    col += 1
                step_end(k)
    return per.stats(seeds, first_run, heading)

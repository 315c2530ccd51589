"""The loop over time of the filters whose state is stacked per run (the UKF's sigma
points, the PF's particles): truth and measurements from the engine's draws, the
statistics every path forms the same way (``chunks.PerRun``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from beliefsim.engine.batch import gate_bounds, simulate_chunk
from beliefsim.engine.chunks import ChunkStats, PerRun
from beliefsim.engine.draws import Workspace, draw_chunk
from beliefsim.metrics import nees as nees_metric
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.scenarios.values import Scenario

Array = NDArray[np.float64]


class Stacked(Protocol):
    """A batch of one filter: each run's mean (N, n) and covariance (N, n, n)."""

    motion: MotionModel
    mean: Array
    cov: Array

    def predict(self, u: Array) -> None: ...

    def update(
        self, z: Array, sensor: MeasurementModel, seen: NDArray[np.bool_] | None, gate: float
    ) -> Array: ...


def run_chunk_stacked(
    scenario: Scenario,
    seeds: NDArray[np.uint64],
    first_run: int,
    keep: bool,
    work: Workspace | None,
    make: Callable[[NDArray[np.uint64]], Stacked],
    at_once: int,
) -> ChunkStats:
    """The statistics of a chunk filtered by ``make(seeds)`` batches of ``at_once`` runs
    at a time (a bound on memory: a PF's particles), equal to the runs one by one."""
    truth = simulate_chunk(scenario, draw_chunk(scenario, seeds, work), work)
    models = scenario.filter_models()
    gates = gate_bounds(scenario)
    K, N = scenario.steps, len(seeds)
    heading = "theta" in scenario.state_names
    due: dict[int, list[tuple[int, int]]] = {}
    for j, ks in enumerate(truth.steps):
        for i, k in enumerate(ks.tolist()):
            due.setdefault(k, []).append((j, i))
    per = PerRun.empty(N, K, sum(len(ks) for ks in truth.steps), len(scenario.state_names), keep)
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

        step_end(0)
        col = 0
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for k in range(1, K + 1):
                flt.predict(us[k - 1])
                for j, i in due.get(k, ()):
                    sensor, seen = truth.row(models, j, i)
                    vis = None if seen is None else seen[a:b]
                    nis[a:b, col] = flt.update(truth.z[j][i][:, a:b].T, sensor, vis, gates[j])
                    col += 1
                step_end(k)
    return per.stats(seeds, first_run, heading)

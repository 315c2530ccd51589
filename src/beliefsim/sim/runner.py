"""The runner: the one place that owns the loop over time and its mutable state.

It feeds a filter the event stream of a simulation (predict with u_k at every
step, then an update for each sensor due at k, in sensor order) and collects a
RunRecord. The filter never sees the truth; the truth is the same whatever filter.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from beliefsim.filters import registry
from beliefsim.filters.base import Belief, Filter
from beliefsim.analysis.metrics import nees as nees_metric
from beliefsim.record.model import INIT, PREDICT, UPDATE, RunRecord, Skip
from beliefsim.scenarios.schema import Scenario
from beliefsim.sim.streams import make_streams
from beliefsim.sim.truth import Simulation, simulate

log = logging.getLogger(__name__)


def run(scenario: Scenario) -> RunRecord:
    """Simulate ``scenario`` from its seed and run its filter: the whole run."""
    streams = make_streams(scenario.seed, len(scenario.sensors))
    sim = simulate(scenario, streams)
    filt = registry.make(scenario.filter.type, streams.filter)
    return run_filter(scenario, sim, filt)


def run_filter(scenario: Scenario, sim: Simulation, filt: Filter) -> RunRecord:
    """Run ``filt`` over the events of ``sim`` and record every belief."""
    motion = scenario.filter_motion()
    sensors = scenario.filter_sensors()
    K = scenario.steps
    n = motion.n
    mnames = scenario.measurement_names
    offsets = np.cumsum([0] + [s.m for s in sensors])
    due: dict[int, list[tuple[int, int]]] = {}
    for j, track in enumerate(sim.sensors):
        for i, k in enumerate(track.steps.tolist()):
            due.setdefault(k, []).append((j, i))
    E = 1 + K + sum(len(t.steps) for t in sim.sensors)
    M = len(mnames)

    k_arr = np.empty(E, dtype=np.int64)
    event = np.empty(E, dtype=np.int8)
    sensor = np.full(E, -1, dtype=np.int64)
    u = np.full((E, 2), math.nan)
    truth = np.empty((E, n))
    mean = np.empty((E, n))
    cov = np.empty((E, n, n))
    z = np.full((E, M), math.nan)
    nu = np.full((E, M), math.nan)
    nis = np.full(E, math.nan)
    skipped: list[Skip] = []

    belief = Belief.of(
        np.array(scenario.initial_state), np.array(scenario.initial_cov), motion.angular
    )
    x = sim.states[0]
    k_arr[0], event[0], truth[0], mean[0], cov[0] = 0, INIT, x, belief.mean, belief.cov
    e = 1
    for k in range(1, K + 1):
        uk = sim.controls[k - 1]
        x = sim.states[k]
        belief, _ = filt.predict(belief, uk, motion)
        k_arr[e], event[e], u[e], truth[e], mean[e], cov[e] = k, PREDICT, uk, x, belief.mean, belief.cov
        e += 1
        for j, i in due.get(k, ()):
            zk = sim.sensors[j].z[i]
            belief, info = filt.update(belief, zk, sensors[j])
            cols = slice(offsets[j], offsets[j + 1])
            k_arr[e], event[e], sensor[e], truth[e] = k, UPDATE, j, x
            mean[e], cov[e] = belief.mean, belief.cov
            z[e, cols] = zk
            if info.skipped is None:
                assert info.innovation is not None
                nu[e, cols] = info.innovation
                nis[e] = info.nis
            else:
                log.warning("k=%d sensor %d: update skipped: %s", k, j, info.skipped)
                skipped.append(Skip(k=k, sensor=j, reason=info.skipped))
            e += 1
    nees = nees_metric(motion.residual(truth, mean), cov)
    return RunRecord(
        scenario=scenario,
        k=k_arr,
        event=event,
        sensor=sensor,
        u=u,
        truth=truth,
        mean=mean,
        cov=cov,
        z=z,
        nu=nu,
        nis=nis,
        nees=nees,
        skipped=tuple(skipped),
    )

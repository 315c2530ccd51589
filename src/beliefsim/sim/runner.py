"""The runner: the one place that owns the loop over time and its mutable state.

It feeds a filter the event stream of a simulation (predict with u_k at every
step, then an update for each sensor due at k, in sensor order) and collects a
RunRecord. The filter never sees the truth; the truth is the same whatever filter.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from beliefsim.analysis.metrics import nees as nees_metric
from beliefsim.filters import registry
from beliefsim.filters.base import Belief, Filter
from beliefsim.record.model import INIT, PREDICT, UPDATE, RunRecord, Skip
from beliefsim.scenarios.schema import Scenario
from beliefsim.sim.streams import make_streams
from beliefsim.sim.truth import Simulation, simulate

log = logging.getLogger(__name__)

_NAN2 = np.full(2, math.nan)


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
    mnames = scenario.measurement_names
    offsets = np.cumsum([0] + [s.m for s in sensors])
    due: dict[int, list[tuple[int, int]]] = {}
    for j, track in enumerate(sim.sensors):
        for i, k in enumerate(track.steps.tolist()):
            due.setdefault(k, []).append((j, i))
    M = len(mnames)

    # Rows are gathered in lists and stacked once at the end: cheaper per step than
    # writing into preallocated arrays.
    k_l: list[int] = [0]
    ev_l: list[int] = [INIT]
    sensor_l: list[int] = [-1]
    u_l: list[np.ndarray] = [_NAN2]
    truth_l: list[np.ndarray] = [sim.states[0]]
    belief = Belief.of(
        np.array(scenario.initial_state), np.array(scenario.initial_cov), motion.angular
    )
    mean_l: list[np.ndarray] = [belief.mean]
    cov_l: list[np.ndarray] = [belief.cov]
    upd_rows: list[tuple[int, int, np.ndarray, np.ndarray | None, float]] = []
    skipped: list[Skip] = []
    states = sim.states
    controls = sim.controls
    for k in range(1, K + 1):
        uk = controls[k - 1]
        x = states[k]
        belief, _ = filt.predict(belief, uk, motion)
        k_l.append(k)
        ev_l.append(PREDICT)
        sensor_l.append(-1)
        u_l.append(uk)
        truth_l.append(x)
        mean_l.append(belief.mean)
        cov_l.append(belief.cov)
        for j, i in due.get(k, ()):
            zk = sim.sensors[j].z[i]
            belief, info = filt.update(belief, zk, sensors[j])
            upd_rows.append((len(k_l), j, zk, info.innovation, info.nis))
            if info.skipped is not None:
                log.warning("k=%d sensor %d: update skipped: %s", k, j, info.skipped)
                skipped.append(Skip(k=k, sensor=j, reason=info.skipped))
            k_l.append(k)
            ev_l.append(UPDATE)
            sensor_l.append(j)
            u_l.append(_NAN2)
            truth_l.append(x)
            mean_l.append(belief.mean)
            cov_l.append(belief.cov)

    E = len(k_l)
    truth = np.array(truth_l)
    mean = np.array(mean_l)
    cov = np.array(cov_l)
    z = np.full((E, M), math.nan)
    nu = np.full((E, M), math.nan)
    nis = np.full(E, math.nan)
    for e, j, zk, nuk, nisk in upd_rows:
        cols = slice(offsets[j], offsets[j + 1])
        z[e, cols] = zk
        if nuk is not None:
            nu[e, cols] = nuk
            nis[e] = nisk
    nees = nees_metric(motion.residual(truth, mean), cov)
    return RunRecord(
        scenario=scenario,
        k=np.array(k_l, dtype=np.int64),
        event=np.array(ev_l, dtype=np.int8),
        sensor=np.array(sensor_l, dtype=np.int64),
        u=np.array(u_l),
        truth=truth,
        mean=mean,
        cov=cov,
        z=z,
        nu=nu,
        nis=nis,
        nees=nees,
        skipped=tuple(skipped),
    )

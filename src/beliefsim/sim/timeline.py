"""The rows of a run, before any filter sees them: a Timeline.

A simulated run's rows come from its schedule (SPEC, "Timeline": init, then each step's
predict and the updates due at it, in sensor then landmark order); a data run's from
its files (SPEC, "Recorded data"): one predict row per controls row at its t, and each
measurement after every prediction up to its t (at equal times the prediction first),
in the order of the file. The runner filters either the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim.record.model import INIT, PREDICT, UPDATE
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import Simulation

Array = NDArray[np.float64]
Ints = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class Timeline:
    """E rows: k, event, sensor and landmark (-1 where none), the inputs u (E, nu) on
    predict rows, the measurement z (E, M) on update rows (NaN elsewhere), the truth
    (E, n) (NaN where none), each step's length dts (K,) and, for a data run, each
    row's time (None: k dt)."""

    k: Ints
    event: NDArray[np.int8]
    sensor: Ints
    landmark: Ints
    u: Array
    z: Array
    truth: Array
    dts: Array
    times: Array | None = None


def reports(tl: Timeline) -> list[tuple[int, int]]:
    """The rows of ``tl`` as spans [a, b): the init row, each predict row alone, and each
    report (a sensor's consecutive update rows at one step and one time) together."""
    E = len(tl.k)
    same = np.zeros(E, dtype=bool)  # row e belongs to row e - 1's report
    up = tl.event == UPDATE
    same[1:] = up[1:] & up[:-1] & (tl.sensor[1:] == tl.sensor[:-1]) & (tl.k[1:] == tl.k[:-1])
    if tl.times is not None:
        same[1:] &= tl.times[1:] == tl.times[:-1]
    starts = np.flatnonzero(~same)
    ends = np.append(starts[1:], E)
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def event_table(
    steps: int, sensor_steps: tuple[Ints, ...]
) -> tuple[Ints, NDArray[np.int8], Ints, Ints]:
    """The rows of a simulated run: k, event and sensor of each, and the measurement index i.

    Row 0 is init at k = 0; each k = 1..K has its predict row, then one update row
    per measurement due at k, in sensor order. ``sensor_steps[j]`` are the steps of
    sensor j's measurements (ascending, a step repeated for each landmark seen); i is
    the index into them (-1 off update rows).
    """
    k_parts = [np.arange(steps + 1, dtype=np.int64)]
    key_parts = [np.zeros(steps + 1, dtype=np.int64)]  # predict (and init) sort first in a k
    sensor_parts = [np.full(steps + 1, -1, dtype=np.int64)]
    i_parts = [np.full(steps + 1, -1, dtype=np.int64)]
    for j, ks in enumerate(sensor_steps):
        k_parts.append(ks)
        key_parts.append(np.full(len(ks), j + 1, dtype=np.int64))
        sensor_parts.append(np.full(len(ks), j, dtype=np.int64))
        i_parts.append(np.arange(len(ks), dtype=np.int64))
    k_all = np.concatenate(k_parts)
    key = np.concatenate(key_parts)
    order = np.lexsort((key, k_all))
    sensor = np.concatenate(sensor_parts)[order]
    event = np.where(sensor >= 0, UPDATE, PREDICT).astype(np.int8)
    event[0] = INIT
    return k_all[order], event, sensor, np.concatenate(i_parts)[order]


def of_simulation(scenario: Scenario, sim: Simulation) -> Timeline:
    """The rows of a simulated run (its steps: those of ``sim``)."""
    k_rows, ev_rows, sensor_rows, i_rows = event_table(
        len(sim.controls), tuple(t.steps for t in sim.sensors)
    )
    E = len(k_rows)
    u = np.full((E, sim.controls.shape[1]), math.nan)
    pred = ev_rows == PREDICT
    u[pred] = sim.controls[k_rows[pred] - 1]
    z = np.full((E, len(scenario.measurement_names)), math.nan)
    landmark = np.full(E, -1, dtype=np.int64)
    upd = np.flatnonzero(ev_rows == UPDATE)
    for j, track in enumerate(sim.sensors):
        rows = upd[sensor_rows[upd] == j]  # in time order: one per measurement
        z[rows[:, None], np.array(scenario.measurement_columns(j))] = track.z[i_rows[rows]]
        if scenario.sensors[j].is_landmark:
            landmark[rows] = track.landmark[i_rows[rows]]
    return Timeline(
        k=k_rows,
        event=ev_rows,
        sensor=sensor_rows,
        landmark=landmark,
        u=u,
        z=z,
        truth=sim.states[k_rows],
        dts=np.full(len(sim.controls), scenario.dt),
    )


def of_data(scenario: Scenario) -> Timeline:
    """The rows of a data run, from its files (scenarios/data.py read and checked them)."""
    from beliefsim.scenarios.data import interpolate_truth

    d = scenario.data
    K, M = d.steps, len(d.meas_t)
    # a measurement follows every prediction up to its time (equal times: predict first)
    km = np.searchsorted(d.controls_t, d.meas_t, side="right").astype(np.int64)
    k_all = np.concatenate([np.arange(K + 1, dtype=np.int64), km])
    kind = np.concatenate([np.zeros(K + 1, np.int64), np.ones(M, np.int64)])
    pos = np.concatenate([np.zeros(K + 1, np.int64), np.arange(M, dtype=np.int64)])
    order = np.lexsort((pos, kind, k_all))
    is_m = kind[order] == 1
    mi = pos[order][is_m]
    E = K + 1 + M
    event = np.where(is_m, UPDATE, PREDICT).astype(np.int8)
    event[0] = INIT
    times = np.concatenate([[d.t0], d.controls_t, d.meas_t])[order]
    u = np.full((E, d.controls_u.shape[1]), math.nan)
    pred = event == PREDICT
    kk = k_all[order]
    u[pred] = d.controls_u[kk[pred] - 1]
    sensor = np.full(E, -1, dtype=np.int64)
    landmark = np.full(E, -1, dtype=np.int64)
    z = np.full((E, len(scenario.measurement_names)), math.nan)
    sensor[is_m] = d.meas_sensor[mi]
    landmark[is_m] = d.meas_landmark[mi]
    z[is_m] = d.meas_z[mi]
    n = len(scenario.state_names)
    truth = np.full((E, n), math.nan)
    if d.truth_t is not None:
        base = scenario.motion.state_names
        truth[:, : len(base)] = interpolate_truth(
            d, times, scenario.truth_motion().angular[: len(base)]
        )
    return Timeline(
        k=kk,
        event=event,
        sensor=sensor,
        landmark=landmark,
        u=u,
        z=z,
        truth=truth,
        dts=np.diff(np.concatenate([[d.t0], d.controls_t])),
        times=times,
    )

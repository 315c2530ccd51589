"""The runner: the one place that owns the loop over time and its mutable state.

It feeds a filter the event stream of a simulation (predict with u_k at every
step, then an update for each sensor due at k, in sensor order) and collects a
RunRecord. The filter never sees the truth; the truth is the same whatever filter.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from beliefsim import _log
from beliefsim.filters import registry
from beliefsim.filters.base import Belief, Filter, UpdateInfo
from beliefsim.metrics import nees as nees_metric
from beliefsim.record.model import INIT, PREDICT, UPDATE, RunRecord, Skip
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.finite import require_finite, step_failed
from beliefsim.sim.streams import make_streams
from beliefsim.sim.truth import Simulation, simulate


def run(scenario: Scenario) -> RunRecord:
    """Simulate ``scenario`` from its seed and run its filter: the whole run."""
    streams = make_streams(scenario.seed, len(scenario.sensors))
    sim = simulate(scenario, streams)
    filt = registry.make(scenario.filter.type, streams.filter, scenario.filter_params)
    record = run_filter(scenario, sim, filt)
    return smoothed(record) if scenario.filter.smooth else record


def smoothed(record: RunRecord) -> RunRecord:
    """``record`` with the RTS smoother's estimate at the end of each step (smoothed.csv)."""
    from dataclasses import replace

    from beliefsim.filters.smoother import rts

    sc = record.scenario
    ends = record.step_end()
    pred = np.flatnonzero(record.event == PREDICT)  # the prior of step k is pred[k - 1]
    post = (record.mean[ends], record.cov[ends])
    prior = (record.mean[pred], record.cov[pred])
    ms_ps = rts(sc.filter.type, sc.filter_motion(), sc.filter_params, post, prior, record.u[pred])
    return replace(record, smoothed=ms_ps)


def event_table(
    steps: int, sensor_steps: tuple[NDArray[np.int64], ...]
) -> tuple[NDArray[np.int64], NDArray[np.int8], NDArray[np.int64], NDArray[np.int64]]:
    """The rows of a run: k, event and sensor of each, and the measurement index i.

    Row 0 is init at k = 0; each k = 1..K has its predict row, then one update row
    per sensor due at k, in sensor order. ``sensor_steps[j]`` are the steps at which
    sensor j reports (ascending); i is the index into them (-1 off update rows).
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


def run_filter(scenario: Scenario, sim: Simulation, filt: Filter) -> RunRecord:
    """Run ``filt`` over the events of ``sim`` and record every belief."""
    steps = tuple(t.steps for t in sim.sensors)
    k_rows, ev_rows, sensor_rows, i_rows = event_table(scenario.steps, steps)
    # per step: the (sensor, measurement) pairs due after its predict
    due: dict[int, list[tuple[int, int]]] = {}
    upd = np.flatnonzero(ev_rows == UPDATE)
    for k, j, i in zip(
        k_rows[upd].tolist(), sensor_rows[upd].tolist(), i_rows[upd].tolist(), strict=True
    ):
        due.setdefault(k, []).append((j, i))
    run = FilterRun(scenario, filt)
    predict, update = run.predict, run.update
    k = 0
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported, below
        try:
            for k, uk in enumerate(list(sim.controls), start=1):
                predict(k, uk)
                if k in due:
                    for j, i in due[k]:
                        track = sim.sensors[j]
                        update(k, j, track.z[i], int(track.landmark[i]))
        except (ArithmeticError, ValueError) as err:
            raise step_failed(k, f"the {scenario.filter.type} filter", err) from None
    return run.record(scenario, sim)


class FilterRun:
    """The filter's side of the one loop over time: its belief, and what each event left
    (means, covariances, update infos, skips, particle clouds), as the events arrive.

    ``run_filter`` feeds it a whole simulation; a live session (``beliefsim drive``) one
    step at a time, so the filter never runs twice over the same steps. ``record`` lays
    out everything the schedule fixes (k, event, controls, truth) around it.
    """

    def __init__(self, scenario: Scenario, filt: Filter) -> None:
        self.filt = filt
        self.motion = scenario.filter_motion()
        self.models = scenario.filter_models()
        belief = Belief.of(
            np.array(scenario.initial_state), np.array(scenario.initial_cov), self.motion.angular
        )
        initialize = getattr(filt, "initialize", None)
        if initialize is not None:  # a sampling filter draws its prior (a PF's particles) here
            belief = initialize(belief)
        self.belief = belief
        self.mean_l: list[np.ndarray] = [belief.mean]
        self.cov_l: list[np.ndarray] = [belief.cov]
        self.row_k: list[int] = [0]
        self.infos: list[UpdateInfo] = []
        self.skipped: list[Skip] = []
        self.notes: list[Skip] = []
        self.keep = int(scenario.filter_params.get("cloud", 0))
        self.clouds: list[np.ndarray] = (
            [] if belief.particles is None else [_cloud(belief.particles, self.keep)]
        )
        self.pairs = [f"P_{a}_{b}" for a in scenario.state_names for b in scenario.state_names]

    def _keep(self, k: int) -> None:
        belief = self.belief
        self.mean_l.append(belief.mean)
        self.cov_l.append(belief.cov)
        self.row_k.append(k)
        if belief.particles is not None:
            self.clouds.append(_cloud(belief.particles, self.keep))

    def predict(self, k: int, u: np.ndarray) -> None:
        """The predict row of step k, with the input u of that step."""
        self.belief, _ = self.filt.predict(self.belief, u, self.motion)
        self._keep(k)

    def update(self, k: int, j: int, z: np.ndarray, landmark: int = 0) -> None:
        """An update row of step k: sensor j's measurement z (of that landmark)."""
        self.belief, info = self.filt.update(self.belief, z, self.models[j][landmark])
        self.infos.append(info)
        if info.skipped is not None:
            if not np.isfinite(self.belief.cov).all():  # overflow, not a skip: stop now
                require_finite(np.array(self.cov_l), np.array(self.row_k),
                               "the estimate's covariance", self.pairs)  # fmt: skip
            _log.get(__name__).warning("k=%d sensor %d: update skipped: %s", k, j, info.skipped)
            self.skipped.append(Skip(k=k, sensor=j, reason=info.skipped))
        if info.note is not None:
            _log.get(__name__).warning("k=%d sensor %d: %s", k, j, info.note)
            self.notes.append(Skip(k=k, sensor=j, reason=info.note))
        self._keep(k)

    def record(self, scenario: Scenario, sim: Simulation) -> RunRecord:
        """The run record of ``scenario`` (its steps: those of ``sim``) so far."""
        motion = self.motion
        mnames = scenario.measurement_names
        M = len(mnames)
        k_rows, ev_rows, sensor_rows, _ = event_table(
            len(sim.controls), tuple(t.steps for t in sim.sensors)
        )
        upd = np.flatnonzero(ev_rows == UPDATE)
        E = len(k_rows)
        mean = np.array(self.mean_l)
        cov = np.array(self.cov_l)
        truth = sim.states[k_rows]
        u = np.full((E, 2), math.nan)
        pred = ev_rows == PREDICT
        u[pred] = sim.controls[k_rows[pred] - 1]
        z = np.full((E, M), math.nan)
        nu = np.full((E, M), math.nan)
        nis = np.full(E, math.nan)
        upd_sensor = sensor_rows[upd]
        landmark = np.full(E, -1, dtype=np.int64)
        for j, track in enumerate(sim.sensors):
            cols = np.array(scenario.measurement_columns(j))
            mine = upd_sensor == j
            rows = upd[mine]  # sensor j's update rows, in time order: one per measurement
            z[rows[:, None], cols] = track.z
            if scenario.sensors[j].is_landmark:
                landmark[rows] = track.landmark
            done = [
                (e, info)
                for e, info, me in zip(upd.tolist(), self.infos, mine.tolist(), strict=True)
                if me and info.innovation is not None
            ]
            if done:
                nu[np.array([e for e, _ in done])[:, None], cols] = np.array(
                    [info.innovation for _, info in done]
                )
                nis[[e for e, _ in done]] = [info.nis for _, info in done]
        with np.errstate(over="ignore", invalid="ignore"):
            nees = nees_metric(motion.residual(truth, mean), cov)
        require_finite(mean, k_rows, "the estimate's", scenario.state_names)
        require_finite(cov, k_rows, "the estimate's covariance", self.pairs)
        require_finite(nu, k_rows, "the innovation", mnames, allow_nan=True)
        require_finite(nis[:, None], k_rows, "the", ["NIS"], allow_nan=True)
        require_finite(nees[:, None], k_rows, "the", ["NEES"], allow_nan=True)
        return RunRecord(
            scenario=scenario,
            k=k_rows,
            event=ev_rows,
            sensor=sensor_rows,
            landmark=landmark,
            u=u,
            truth=truth,
            mean=mean,
            cov=cov,
            z=z,
            nu=nu,
            nis=nis,
            nees=nees,
            skipped=tuple(self.skipped),
            notes=tuple(self.notes),
            particles=np.array(self.clouds, dtype=np.float32) if self.clouds else None,
        )


def _cloud(X: np.ndarray, keep: int) -> np.ndarray:
    """Up to ``keep`` particles, evenly strided (what particles.npz stores per event)."""
    if keep <= 0 or len(X) <= keep:
        return np.asarray(X, dtype=np.float32)
    step = len(X) / keep
    return np.asarray(X[(np.arange(keep) * step).astype(int)], dtype=np.float32)

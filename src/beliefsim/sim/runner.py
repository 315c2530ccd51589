"""The runner: the one place that owns the loop over time and its mutable state.

It feeds a filter the event stream of a simulation (predict with u_k at every
step, then an update for each sensor due at k, in sensor order) and collects a
RunRecord. The filter never sees the truth; the truth is the same whatever filter.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim import _log
from beliefsim.filters import registry
from beliefsim.filters.base import Belief, Filter, UpdateInfo
from beliefsim.metrics import chi2_quantile
from beliefsim.metrics import nees as nees_metric
from beliefsim.record.model import PREDICT, REJECTED, UPDATE, RunRecord, Skip
from beliefsim.scenarios.values import Scenario
from beliefsim.sim import timeline
from beliefsim.sim.finite import require_finite, step_failed
from beliefsim.sim.streams import make_streams
from beliefsim.sim.timeline import event_table

__all__ = ["FilterRun", "event_table", "filter_rows", "run", "run_filter", "smoothed"]
from beliefsim.sim.truth import Simulation, simulate

if TYPE_CHECKING:
    from beliefsim.sim.associate import KnownMapAssociator


def run(scenario: Scenario) -> RunRecord:
    """Simulate ``scenario`` from its seed (or read its data) and run its filter."""
    if scenario.filter.smooth and scenario.slam_sensor is not None:
        from beliefsim.sim.full_slam import require_gtsam

        require_gtsam()  # before the filter runs: a missing extra is said at once
    streams = make_streams(scenario.seed, len(scenario.sensors))
    filt = registry.make(scenario.filter.type, streams.filter, scenario.filter_params)
    if scenario.data is not None:
        record = filter_rows(scenario, timeline.of_data(scenario), filt)
    else:
        record = run_filter(scenario, simulate(scenario, streams), filt)
    return smoothed(record) if scenario.filter.smooth else record


def smoothed(record: RunRecord) -> RunRecord:
    """``record`` with the RTS smoother's estimate at the end of each step (smoothed.csv)."""
    from dataclasses import replace

    from beliefsim.filters.smoother import rts

    sc = record.scenario
    if record.slam is not None:  # the full-SLAM smoother (GTSAM: the slam extra)
        from beliefsim.sim.full_slam import smooth_map

        steps, lm = smooth_map(record)
        return replace(record, smoothed=steps, slam=replace(record.slam, smoothed=lm))
    ends = record.step_end()
    pred = np.flatnonzero(record.event == PREDICT)  # the prior of step k is pred[k - 1]
    post = (record.mean[ends], record.cov[ends])
    prior = (record.mean[pred], record.cov[pred])
    motion = sc.filter_motion()
    motions: Any = motion
    if sc.data is not None:  # a data run: each step its own length (dts as the filter's)
        by_dt = {sc.dt: motion}
        motions = [
            by_dt.get(dt) or by_dt.setdefault(dt, sc.filter_motion(dt))
            for dt in np.diff(record.t[ends]).tolist()
        ]
    ms_ps = rts(sc.filter.type, motions, sc.filter_params, post, prior, record.u[pred])
    return replace(record, smoothed=ms_ps)


def run_filter(scenario: Scenario, sim: Simulation, filt: Filter) -> RunRecord:
    """Run ``filt`` over the events of ``sim`` and record every belief."""
    return filter_rows(scenario, timeline.of_simulation(scenario, sim), filt)


def filter_rows(scenario: Scenario, tl: timeline.Timeline, filt: Filter) -> RunRecord:
    """Run ``filt`` over the rows of ``tl`` (a simulation's or a data run's)."""
    run = filter_run(scenario, filt)
    predict = run.predict
    cols = [np.array(scenario.measurement_columns(j)) for j in range(len(scenario.sensors))]
    k = 0
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported, below
        try:
            for a, b in timeline.reports(tl):
                k, j = int(tl.k[a]), int(tl.sensor[a])
                if tl.event[a] == PREDICT:
                    predict(k, tl.u[a], float(tl.dts[k - 1]))
                elif tl.event[a] == UPDATE:
                    run.report(k, j, tl.z[a:b, cols[j]], tl.landmark[a:b])
        except (ArithmeticError, ValueError) as err:
            raise step_failed(k, f"the {scenario.filter.type} filter", err) from None
    return run.record_rows(scenario, tl)


def filter_run(scenario: Scenario, filt: Filter) -> FilterRun:
    """The filter's side of a run of ``scenario``: a SlamRun (sim/mapping.py) where a
    sensor estimates its landmarks, else a FilterRun."""
    if scenario.slam_sensor is not None:
        from beliefsim.sim.mapping import SlamRun

        return SlamRun(scenario, filt)
    return FilterRun(scenario, filt)


class FilterRun:
    """The filter's side of the one loop over time: its belief, and what each event left
    (means, covariances, update infos, skips, particle clouds), as the events arrive.

    ``run_filter`` feeds it a whole simulation; a live session (``beliefsim drive``) one
    step at a time, so the filter never runs twice over the same steps. ``record`` lays
    out everything the schedule fixes (k, event, controls, truth) around it.
    """

    def __init__(self, scenario: Scenario, filt: Filter) -> None:
        self.filt = filt
        self.scenario = scenario
        self.motion = scenario.filter_motion()
        self._motions = {scenario.dt: self.motion}
        self.models = scenario.filter_models()
        belief = Belief.of(
            scenario.initial_mean(), scenario.initial_covariance(), self.motion.angular
        )
        initialize = getattr(filt, "initialize", None)
        if initialize is not None:  # a sampling filter draws its prior (a PF's particles) here
            belief = initialize(belief)
        self.belief = belief
        self.mean_l: list[np.ndarray] = [belief.mean]
        self.cov_l: list[np.ndarray] = [belief.cov]
        self.row_k: list[int] = [0]
        self.infos: list[UpdateInfo] = []
        self.rejected: list[int] = []  # which updates (in order) the gate rejected
        self.gates = [
            math.inf if s.gate is None else chi2_quantile(s.gate, len(s.measurement_names))
            for s in scenario.sensors
        ]
        self.skipped: list[Skip] = []
        self.notes: list[Skip] = []
        self.keep = int(scenario.filter_params.get("cloud", 0))
        self.clouds: list[np.ndarray] = (
            [] if belief.particles is None else [_cloud(belief.particles, self.keep)]
        )
        self.pairs = [f"P_{a}_{b}" for a in scenario.state_names for b in scenario.state_names]
        self.associators: dict[int, KnownMapAssociator] = {}
        if scenario.slam_sensor is None:  # SLAM's own: sim/mapping.py
            from beliefsim.sim.associate import KnownMapAssociator

            self.associators = {j: KnownMapAssociator(s) for j, s in enumerate(scenario.sensors)
                                if s.association != "known"}  # fmt: skip

    def _keep(self, k: int) -> None:
        belief = self.belief
        self.mean_l.append(belief.mean)
        self.cov_l.append(belief.cov)
        self.row_k.append(k)
        if belief.particles is not None:
            self.clouds.append(_cloud(belief.particles, self.keep))

    def predict(self, k: int, u: np.ndarray, dt: float | None = None) -> None:
        """The predict row of step k, with the input u of that step (over dt seconds)."""
        motion = self.motion
        if dt is not None and dt != self.scenario.dt:  # a data run's own step
            motion = self._motions.get(dt) or self._motions.setdefault(
                dt, self.scenario.filter_motion(dt)
            )
        self.belief, _ = self.filt.predict(self.belief, u, motion)
        self._keep(k)

    def report(self, k: int, j: int, zs: np.ndarray, labels: np.ndarray) -> None:
        """One report of sensor j at step k: its measurements zs (M, m) in order, each
        with its landmark label (-1: none), one update row each; a sensor with an
        unknown association pairs them with its map itself (sim/associate.py)."""
        if j in self.associators:
            self.associators[j].report(self, k, j, np.asarray(zs, dtype=np.float64))
            return
        for z, lm in zip(zs, labels.tolist(), strict=True):
            self.update(k, j, z, max(lm, 0))

    def reject(self, k: int, j: int, z: np.ndarray) -> None:
        """An update row of a measurement paired with no landmark: the belief stays."""
        self.rejected.append(len(self.infos))
        self.infos.append(UpdateInfo(np.asarray(z), None, None, None, None, math.nan))
        self._keep(k)

    def update(self, k: int, j: int, z: np.ndarray, landmark: int = 0) -> None:
        """An update row of step k: sensor j's measurement z (of that landmark). A gated
        sensor's measurement whose NIS exceeds its chi-square bound is rejected: the
        belief stays as it was, the row keeps z, the innovation and the NIS."""
        before = self.belief
        self.belief, info = self.filt.update(before, z, self.models[j][landmark])
        if info.skipped is None and info.nis > self.gates[j]:
            self.belief = before
            self.rejected.append(len(self.infos))
        self.infos.append(info)
        if info.skipped is not None:
            if not np.isfinite(self.belief.cov).all():  # overflow, not a skip: stop now
                require_finite(np.array(self.cov_l), np.array(self.row_k),
                               "the estimate's covariance", self.pairs)  # fmt: skip
            _log.get(__name__).warning("k=%d sensor %d: update skipped: %s", k, j, info.skipped)
            self.skipped.append(Skip(k=k, sensor=j, reason=info.skipped))
        if info.note is not None:
            if not np.isfinite(self.belief.cov).all():  # overflow, not a recovery: stop now
                self._keep(k)
                require_finite(np.array(self.cov_l), np.array(self.row_k),
                               "the estimate's covariance", self.pairs)  # fmt: skip
            _log.get(__name__).warning("k=%d sensor %d: %s", k, j, info.note)
            self.notes.append(Skip(k=k, sensor=j, reason=info.note))
        self._keep(k)

    def record(self, scenario: Scenario, sim: Simulation) -> RunRecord:
        """The run record of ``scenario`` (its steps: those of ``sim``) so far."""
        return self.record_rows(scenario, timeline.of_simulation(scenario, sim))

    def record_rows(self, scenario: Scenario, tl: timeline.Timeline) -> RunRecord:
        """The run record of ``scenario`` over the rows of ``tl`` (filtered so far)."""
        motion = self.motion
        mnames = scenario.measurement_names
        k_rows, ev_rows = tl.k, tl.event.copy()
        upd = np.flatnonzero(ev_rows == UPDATE)
        E = len(k_rows)
        mean = np.array(self.mean_l)
        cov = np.array(self.cov_l)
        truth = tl.truth
        nu = np.full(tl.z.shape, math.nan)
        nis = np.full(E, math.nan)
        for j in range(len(scenario.sensors)):
            cols = np.array(scenario.measurement_columns(j))
            mine = tl.sensor[upd] == j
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
        ev_rows[upd[self.rejected]] = REJECTED
        with np.errstate(over="ignore", invalid="ignore"):
            nees = nees_metric(motion.residual(truth, mean), cov)
        require_finite(mean, k_rows, "the estimate's", scenario.state_names)
        require_finite(cov, k_rows, "the estimate's covariance", self.pairs)
        require_finite(nu, k_rows, "the innovation", mnames, allow_nan=True)
        require_finite(nis[:, None], k_rows, "the", ["NIS"], allow_nan=True)
        require_finite(nees[:, None], k_rows, "the", ["NEES"], allow_nan=True)
        landmark, true_landmark = tl.landmark, None
        if self.associators:  # the filter's ids; the truth's (or the data's) kept beside
            mine = np.isin(tl.sensor, list(self.associators)) & (tl.event == UPDATE)
            true_landmark = np.where(mine, tl.landmark, -1).astype(np.int64)
            landmark = np.where(mine, -1, tl.landmark)
            for a in self.associators.values():
                if a.ids:
                    landmark[upd[np.array(list(a.ids))]] = list(a.ids.values())
        return RunRecord(
            scenario=scenario,
            k=k_rows,
            event=ev_rows,
            sensor=tl.sensor,
            landmark=landmark,
            true_landmark=true_landmark,
            u=tl.u,
            truth=truth,
            mean=mean,
            cov=cov,
            z=tl.z,
            nu=nu,
            nis=nis,
            nees=nees,
            skipped=tuple(self.skipped),
            notes=tuple(self.notes),
            particles=np.array(self.clouds, dtype=np.float32) if self.clouds else None,
            times=tl.times,
        )


def _cloud(X: np.ndarray, keep: int) -> np.ndarray:
    """Up to ``keep`` particles, evenly strided (what particles.npz stores per event)."""
    if keep <= 0 or len(X) <= keep:
        return np.asarray(X, dtype=np.float32)
    step = len(X) / keep
    return np.asarray(X[(np.arange(keep) * step).astype(int)], dtype=np.float32)

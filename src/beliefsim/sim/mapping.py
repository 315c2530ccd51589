"""The filter's side of a SLAM run (SPEC, "Build the map"): the runner's FilterRun with
the landmarks in the state (filters/slam.py, a stack of one run).

The record keeps the robot's belief in its state columns, as every record does; the
map goes to ``RunRecord.slam`` (map.csv, map_trace.csv): each landmark's estimate and
covariance after each report, the row that placed it, and the NEES of the whole
state (robot and placed landmarks) where the truth is known.
"""

from __future__ import annotations

import math

import numpy as np

from beliefsim.filters import slam
from beliefsim.filters.base import Belief, Filter, StackUpdate, UpdateInfo
from beliefsim.filters.ekf import NOT_PD
from beliefsim.models.sensors import LANDMARK_EPSILON, RangeBearing, RangeOnly
from beliefsim.record.model import (
    DEFERRED,
    NEW_LANDMARK,
    REJECTED,
    UPDATE,
    MapRecord,
    RunRecord,
)
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.runner import FilterRun
from beliefsim.sim.timeline import Timeline

Array = np.ndarray


class SlamRun(FilterRun):
    """FilterRun for a scenario whose sensor ``scenario.slam_sensor`` estimates its
    landmarks: the EKF on the robot and the map (``filter.jacobians`` standard or
    first_estimates)."""

    def __init__(self, scenario: Scenario, filt: Filter) -> None:
        super().__init__(scenario, filt)
        j = scenario.slam_sensor
        assert j is not None
        self.j = j
        r = len(scenario.state_names)
        self.layout = slam.MapLayout(r, scenario.map_slots(), self.motion.angular)
        L, n = self.layout.slots, self.layout.n
        self.mean = np.zeros((1, n))
        self.cov = np.zeros((1, n, n))
        self.mean[0, :r] = self.belief.mean
        self.cov[0, :r, :r] = self.belief.cov
        R = scenario.filter.measurement_noise_scale * np.array(
            scenario.filter.measurement_noise_cov[j]
        )
        spec = scenario.sensors[j]
        self.bias_state = scenario._bias_index(j)
        self.scale_state = scenario._scale_index(j)
        self.sensor: RangeBearing | RangeOnly = (
            RangeBearing(np.zeros(2), R)
            if spec.type == "range_bearing"
            else RangeOnly(
                np.zeros(2),
                R,
                bias=spec.bias,
                bias_state=self.bias_state,
                scale_state=self.scale_state,
            )
        )
        self.sigma = math.sqrt(float(R[0, 0]))
        #: range-only: each unplaced landmark's sightings (position estimate, range)
        self.pending: dict[int, list[tuple[Array, float]]] = {}
        self.deferred_rows: list[int] = []  # which updates (in order) were kept for later
        self.fej = scenario.filter.jacobians == "first_estimates"
        self.first_pose = self.mean[:, :2].copy()
        self.first_robot = self.mean[:, :r].copy()
        self.first_landmark = np.zeros((L, 2))
        self.placed = np.zeros(L, dtype=bool)
        self.created = np.full(L, -1, dtype=np.int64)
        self.n_updates = np.zeros(L, dtype=np.int64)
        self.new_rows: list[int] = []  # which updates (in order) placed a landmark
        self.full: list[tuple[Array, Array]] = [(self.mean[0], self.cov[0])]
        self.trace: list[tuple[int, Array, Array]] = []

    def _set(self, mean: Array, cov: Array) -> None:
        self.mean, self.cov = mean, cov
        r = self.layout.r
        self.belief = Belief.of(mean[0, :r], cov[0, :r, :r], self.belief.angular)
        self.full.append((mean[0], cov[0]))

    def predict(self, k: int, u: np.ndarray, dt: float | None = None) -> None:
        motion = self.motion
        if dt is not None and dt != self.scenario.dt:  # a data run's own step
            motion = self._motions.get(dt) or self._motions.setdefault(
                dt, self.scenario.filter_motion(dt)
            )
        first = self.first_pose if self.fej else None
        mean, cov = slam.predict_stack(self.layout, self.mean, self.cov, u, motion, first)
        self.first_pose = mean[:, :2].copy()  # pose k's first estimate: its prior
        self.first_robot = mean[:, : self.layout.r].copy()
        self._set(mean, cov)
        self._keep(k)

    def update(self, k: int, j: int, z: np.ndarray, landmark: int = 0) -> None:
        if j != self.j:
            self._update_robot(k, j, z, landmark)
            return
        z = np.asarray(z, dtype=np.float64)
        if not self.placed[landmark]:
            if isinstance(self.sensor, RangeBearing):  # placed from its first sighting
                mean, cov = slam.place_stack(self.layout, self.mean, self.cov, landmark,
                                             z[None], self.sensor)  # fmt: skip
            else:  # range only: kept until its sightings place it (decision 0020)
                placed = self._delayed(landmark, float(z[0]))
                if placed is None:
                    self.deferred_rows.append(len(self.infos))
                    self.infos.append(UpdateInfo(z, None, None, None, None, math.nan))
                    self._set(self.mean, self.cov)
                    self._keep_map(k)
                    return
                mean, cov = placed
            self.placed[landmark] = True
            self.created[landmark] = len(self.mean_l)  # the row this update writes
            self.first_landmark[landmark] = mean[0, self.layout.at(landmark)]
            self.new_rows.append(len(self.infos))
            self.infos.append(UpdateInfo(z, None, None, None, None, math.nan))
            self._set(mean, cov)
            self._keep_map(k)
            return
        at = self.layout.at(landmark)
        rho = float(np.hypot(*(self.mean[0, at] - self.mean[0, :2])))
        if rho < LANDMARK_EPSILON:
            self._skip(k, j, z, f"estimate within {LANDMARK_EPSILON:g} m of landmark "
                       f"{landmark}'s estimate (range {rho:.3g} m): not linearisable")  # fmt: skip
            return
        first = (self.first_robot, self.first_landmark[landmark][None]) if self.fej else None
        out = slam.landmark_update(self.layout, self.mean, self.cov, landmark, z[None],
                                   self.sensor, first)  # fmt: skip
        self._apply(k, j, z, out, landmark)

    def _delayed(self, landmark: int, z: float) -> tuple[Array, Array] | None:
        """Buffer a range-only sighting; the state with the landmark placed once its
        sightings locate it (filters/slam.locate_from_ranges), else None."""
        seen = self.pending.setdefault(landmark, [])
        seen.append((self.mean[0, :2].copy(), z))
        if len(seen) < slam.MIN_SIGHTINGS or (len(seen) - slam.MIN_SIGHTINGS) % slam.TRY_EVERY:
            return None
        x = self.mean[0]
        known = self.sensor.bias if isinstance(self.sensor, RangeOnly) else 0.0
        bias = known + (0.0 if self.bias_state is None else float(x[self.bias_state]))
        scale = 0.0 if self.scale_state is None else float(x[self.scale_state])
        positions = np.array([p for p, _ in seen])
        ranges = np.array([r for _, r in seen])
        fix = slam.locate_from_ranges(positions, ranges, bias, scale, self.sigma)
        if isinstance(fix, str):
            return None
        del self.pending[landmark]  # their information is in the fix
        return slam.place_fix(self.layout, self.mean, self.cov, landmark, fix,
                              self.bias_state, self.scale_state)  # fmt: skip

    def _update_robot(self, k: int, j: int, z: np.ndarray, landmark: int) -> None:
        """A sensor of the robot alone (a linear sensor, a landmark sensor with its map)."""
        model = self.models[j][landmark]
        r = self.layout.r
        xr = self.mean[0, :r]
        reason = model.singularity(xr)
        if reason is not None:
            self._skip(k, j, z, reason)
            return
        H = np.asarray(model.H(xr))
        Hs = np.zeros((1, model.m, r))
        Hs[0, :, : H.shape[-1]] = H
        z_hat = np.asarray(model.h(xr), dtype=np.float64)
        nu = model.residual(np.asarray(z, dtype=np.float64), z_hat)
        out = slam.kalman_update_cols(self.layout, self.mean, self.cov, nu[None], z_hat[None],
                                      Hs, np.arange(r), model.noise_cov)  # fmt: skip
        self._apply(k, j, z, out, None)

    def _apply(self, k: int, j: int, z: Array, out: StackUpdate, landmark: int | None) -> None:
        if not out.applied[0]:
            self._skip(k, j, z, NOT_PD)
            return
        info = UpdateInfo(z, out.z_hat[0], out.nu[0], out.S[0], out.K[0], float(out.nis[0]))
        if info.nis > self.gates[j]:
            self.rejected.append(len(self.infos))
            self.infos.append(info)
            self._set(self.mean, self.cov)
        else:
            self.infos.append(info)
            if landmark is not None:
                self.n_updates[landmark] += 1
            self._set(out.mean, out.cov)
        self._keep_map(k)  # any update moves the map, through its cross-covariances

    def _skip(self, k: int, j: int, z: Array, reason: str) -> None:
        from beliefsim import _log
        from beliefsim.record.model import Skip

        self.infos.append(UpdateInfo.skip(z, reason))
        _log.get(__name__).warning("k=%d sensor %d: update skipped: %s", k, j, reason)
        self.skipped.append(Skip(k=k, sensor=j, reason=reason))
        self._set(self.mean, self.cov)
        self._keep_map(k)

    def _keep_map(self, k: int) -> None:
        self._keep(k)
        lay = self.layout
        m = self.mean[0, lay.r :].reshape(-1, 2).copy()
        idx = lay.r + 2 * np.arange(lay.slots)
        c = np.stack(
            [
                np.stack([self.cov[0, idx, idx], self.cov[0, idx, idx + 1]], axis=-1),
                np.stack([self.cov[0, idx + 1, idx], self.cov[0, idx + 1, idx + 1]], axis=-1),
            ],
            axis=-2,
        )
        m[~self.placed] = math.nan
        c[~self.placed] = math.nan
        if self.trace and self.trace[-1][0] == k:
            self.trace[-1] = (k, m, c)
        else:
            self.trace.append((k, m, c))

    def record_rows(self, scenario: Scenario, tl: Timeline) -> RunRecord:
        from dataclasses import replace

        rec = super().record_rows(scenario, tl)
        event = rec.event.copy()
        upd = np.flatnonzero(tl.event == UPDATE)
        event[upd[self.new_rows]] = NEW_LANDMARK
        event[upd[self.deferred_rows]] = DEFERRED
        mine = (tl.sensor == self.j) & (tl.event == UPDATE)
        true_landmark = np.where(mine, tl.landmark, -1).astype(np.int64)
        # a rejected measurement is of no landmark of the filter's (SPEC): its id empty
        landmark = np.where(mine & (event == REJECTED), -1, rec.landmark)
        lm = scenario.sensors[self.j].landmarks
        truth_map = np.array(lm, dtype=np.float64) if len(lm) == self.layout.slots else None
        L = self.layout.slots
        if self.trace:
            trace_k = np.array([t[0] for t in self.trace], dtype=np.int64)
            trace_mean = np.array([t[1] for t in self.trace])
            trace_cov = np.array([t[2] for t in self.trace])
        else:
            trace_k = np.zeros(1, dtype=np.int64)
            trace_mean = np.full((1, L, 2), math.nan)
            trace_cov = np.full((1, L, 2, 2), math.nan)
        return replace(
            rec,
            event=event,
            landmark=landmark,
            slam=MapRecord(
                true_landmark=true_landmark,
                nees_map=self._nees_map(rec.truth, truth_map),
                trace_k=trace_k,
                trace_mean=trace_mean,
                trace_cov=trace_cov,
                created=self.created.copy(),
                updates=self.n_updates.copy(),
                truth=truth_map,
            ),
        )

    def _nees_map(self, truth: Array, truth_map: Array | None) -> Array:
        """The NEES of the whole state at each row (NaN where the truth is unknown): the
        rows between two placements share a layout, so each such span is one stack."""
        E = len(self.full)
        out = np.full(E, math.nan)
        if truth_map is None:
            return out
        lay = self.layout
        mean = np.array([m for m, _ in self.full])
        cov = np.array([c for _, c in self.full])
        err = np.empty_like(mean)
        err[:, : lay.r] = self.motion.residual(truth, mean[:, : lay.r])
        # truth - estimate, as the robot's error
        err[:, lay.r :] = (truth_map[None] - mean[:, lay.r :].reshape(E, -1, 2)).reshape(E, -1)
        starts = sorted({0, *(int(c) for c in self.created if c >= 0)})
        for a, b in zip(starts, [*starts[1:], E], strict=True):
            placed = (self.created >= 0) & (self.created <= a)
            out[a:b] = slam.map_nees(lay, err[a:b], cov[a:b], placed)
        return out

"""The filter's side of a SLAM run (SPEC, "Build the map"): the runner's FilterRun with
the landmarks in the state (filters/slam.py, a stack of one run).

The record keeps the robot's belief in its state columns, as every record does; the
map goes to ``RunRecord.slam`` (map.csv, map_trace.csv): each landmark's estimate and
covariance after each report, the row that placed it, and the NEES of the whole
state (robot and placed landmarks) where the truth is known.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
from numpy.typing import NDArray

from beliefsim.filters import fastslam, slam, slam_ukf
from beliefsim.filters.base import Belief, Filter, StackUpdate, UpdateInfo
from beliefsim.filters.ekf import NOT_PD
from beliefsim.filters.pf import PF
from beliefsim.filters.ukf import UKF
from beliefsim.gaussian import cholesky_where
from beliefsim.models.base import MeasurementModel
from beliefsim.models.sensors import LANDMARK_EPSILON, BearingOnly, RangeBearing, RangeOnly
from beliefsim.record.model import (
    DEFERRED,
    NEW_LANDMARK,
    REJECTED,
    UPDATE,
    MapRecord,
    RunRecord,
)
from beliefsim.scenarios.kinds import kind_of
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.associate import Associator, stands_for
from beliefsim.sim.map_nees import WholeStates
from beliefsim.sim.runner import FilterRun
from beliefsim.sim.timeline import Timeline

Array = np.ndarray


class SlamRun(FilterRun):
    """FilterRun for a scenario whose sensor ``scenario.slam_sensor`` estimates its
    landmarks: the EKF on the robot and the map (``filter.jacobians`` standard or
    first_estimates), the UKF (filters/slam_ukf.py) or FastSLAM 1.0, the particle
    filter's (filters/fastslam.py)."""

    def __init__(self, scenario: Scenario, filt: Filter) -> None:
        super().__init__(scenario, filt)
        j = scenario.slam_sensor
        assert j is not None
        self.j = j
        r = len(scenario.state_names)
        spec = scenario.sensors[j]
        L = scenario.map_slots()
        # bearing only: a ray per slot until the landmark is placed (decision 0028)
        anchors = L if spec.type == "bearing" else 0
        self.layout = slam.MapLayout(r, L, self.motion.angular, anchors)
        n = self.layout.n
        self.mean = np.zeros((1, n))
        self.cov = np.zeros((1, n, n))
        self.mean[0, :r] = self.belief.mean
        self.cov[0, :r, :r] = self.belief.cov
        R = scenario.filter.measurement_noise_scale * np.array(
            scenario.filter.measurement_noise_cov[j]
        )
        self.bias_state = scenario._bias_index(j)
        self.scale_state = scenario._scale_index(j)
        slam_model = kind_of(spec).slam_model
        assert slam_model is not None  # the parser refuses estimate_landmarks otherwise
        self.sensor = cast(
            "RangeBearing | RangeOnly | BearingOnly",
            slam_model(spec, R, self.bias_state, self.scale_state),
        )
        self.sigma = math.sqrt(float(R[0, 0]))
        #: range-only: each unplaced landmark's sightings (position estimate, range)
        self.pending: dict[int, list[tuple[Array, float]]] = {}
        #: bearing-only: which unplaced landmarks have their first ray in the state
        self.anchored = np.zeros(L, dtype=bool)
        self.deferred_rows: list[int] = []  # which updates (in order) were kept for later
        self.fej = scenario.filter.jacobians == "first_estimates"
        #: the unscented filter on the same state (None: the EKF)
        self.ukf = filt if isinstance(filt, UKF) else None
        #: FastSLAM: the particle filter's particles (drawn by the runner), each with its
        #: landmark EKFs (None: a Gaussian filter)
        self.pf = filt if isinstance(filt, PF) else None
        self.parts: fastslam.Particles | None = None
        if self.pf is not None:
            X, logw = self.belief.particles, self.belief.log_weights
            assert X is not None and logw is not None
            self.parts = fastslam.Particles(np.array(X)[None], np.array(logw)[None],
                                            np.zeros((1, len(X), L, 2)),
                                            np.zeros((1, len(X), L, 2, 2)))  # fmt: skip
        self.first_pose = self.mean[:, :2].copy()
        self.first_robot = self.mean[:, :r].copy()
        self.first_landmark = np.zeros((L, 2))
        self.placed = np.zeros(L, dtype=bool)
        self.created = np.full(L, -1, dtype=np.int64)
        self.n_updates = np.zeros(L, dtype=np.int64)
        self.new_rows: list[int] = []  # which updates (in order) placed a landmark
        self.keep_full = len(spec.landmarks) > 0
        self.full = WholeStates()
        if self.keep_full:
            self.full.keep(self.mean[0], self.cov[0])
        self.trace: list[tuple[int, Array, Array]] = []
        self.associator: Associator | None = None
        if spec.association != "known":
            self.associator = Associator(spec, self.sensor)

    def _set(self, mean: Array, cov: Array) -> None:
        self.mean, self.cov = mean, cov
        r = self.layout.r
        self.belief = Belief.of(mean[0, :r], cov[0, :r, :r], self.belief.angular)
        if self.parts is not None:  # the robot's particles, for particles.npz and the views
            X, lw = self.parts.X[0].copy(), self.parts.logw[0].copy()
            X.setflags(write=False)
            lw.setflags(write=False)
            self.belief = self.belief._replace(particles=X, log_weights=lw)
        if self.keep_full:  # the whole state's NEES needs it (a map without truth: not)
            self.full.keep(mean[0], cov[0])

    def predict(self, k: int, u: np.ndarray, dt: float | None = None) -> None:
        motion = self.motion
        if dt is not None and dt != self.scenario.dt:  # a data run's own step
            motion = self._motions.get(dt) or self._motions.setdefault(
                dt, self.scenario.filter_motion(dt)
            )
        if self.parts is not None:
            assert self.pf is not None
            self.parts, recovered = fastslam.predict(self.parts, u, motion, self.pf,
                                                     [self.pf.rng])  # fmt: skip
            if recovered[0]:
                self._note(k, self.j)
            mean, cov = fastslam.summary(self.parts, self.layout, self.placed[None])
        elif self.ukf is not None:
            mean, cov = slam_ukf.predict_stack(self.layout, self.mean, self.cov, u, motion,
                                               self.ukf)  # fmt: skip
        else:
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
                self.place(k, landmark, z)
                return
            if isinstance(self.sensor, BearingOnly):  # decision 0028
                self._from_bearings(k, landmark, z)
                return
            placed = self._delayed(landmark, float(z[0]))  # range only: decision 0020
            if placed is None:
                self.defer(k, z)
            else:
                self._placed(k, landmark, z, *placed)
            return
        self.update_landmark(k, j, z, landmark)

    def report(self, k: int, j: int, zs: np.ndarray, labels: np.ndarray) -> None:
        if j != self.j or self.associator is None:
            super().report(k, j, zs, labels)
        else:  # which landmark each is: the associator's (sim/associate.py)
            self.associator.report(self, k, np.asarray(zs, dtype=np.float64))

    def place(self, k: int, landmark: int, z: Array) -> None:
        """An update row that places slot ``landmark`` from its sighting z (range/bearing)."""
        if landmark >= self.layout.slots:
            self._grow(landmark + 1)
        assert isinstance(self.sensor, RangeBearing)
        if self.parts is not None:
            self.parts = fastslam.place(self.parts, landmark, z[None], self.sensor)
            placed = self.placed.copy()
            placed[landmark] = True
            mean, cov = fastslam.summary(self.parts, self.layout, placed[None])
        elif self.ukf is not None:
            mean, cov = slam_ukf.place_stack(self.layout, self.mean, self.cov, landmark,
                                             z[None], self.sensor, self.ukf)  # fmt: skip
        else:
            mean, cov = slam.place_stack(self.layout, self.mean, self.cov, landmark, z[None],
                                         self.sensor)  # fmt: skip
        self._placed(k, landmark, z, mean, cov)

    def _placed(self, k: int, landmark: int, z: Array, mean: Array, cov: Array) -> None:
        self.placed[landmark] = True
        self.created[landmark] = len(self.mean_l)  # the row this update writes
        self.first_landmark[landmark] = mean[0, self.layout.at(landmark)]
        self.new_rows.append(len(self.infos))
        self.infos.append(UpdateInfo(z, None, None, None, None, math.nan))
        self._set(mean, cov)
        self._keep_map(k)

    def defer(self, k: int, z: Array) -> None:
        """An update row kept for later (a landmark not placed yet, a tentative one)."""
        self.deferred_rows.append(len(self.infos))
        self.infos.append(UpdateInfo(z, None, None, None, None, math.nan))
        self._set(self.mean, self.cov)
        self._keep_map(k)

    def reject(self, k: int, j: int, z: Array) -> None:
        """An update row of a measurement of no landmark (ambiguous, or clutter)."""
        self.rejected.append(len(self.infos))
        self.infos.append(UpdateInfo(z, None, None, None, None, math.nan))
        self._set(self.mean, self.cov)
        self._keep_map(k)

    def _grow(self, slots: int) -> None:
        """Room for at least ``slots`` landmarks (an unknown association finds them as it
        goes): the padded state doubles, its new slots unplaced (zero)."""
        old = self.layout
        L = max(slots, 2 * old.slots, 8)
        self.layout = slam.MapLayout(old.r, L, old.angular, L if old.anchors else 0)
        n = self.layout.n
        # where each old entry goes: the robot and the map stay, the anchors move up
        a0 = old.r + 2 * old.slots
        to = np.r_[0:a0, self.layout.r + 2 * L + np.arange(old.n - a0)]
        mean, cov = np.zeros((1, n)), np.zeros((1, n, n))
        mean[:, to] = self.mean
        cov[:, to[:, None], to[None, :]] = self.cov
        self.mean, self.cov = mean, cov
        extra = L - old.slots
        self.anchored = np.concatenate([self.anchored, np.zeros(extra, dtype=bool)])
        self.first_landmark = np.concatenate([self.first_landmark, np.zeros((extra, 2))])
        self.placed = np.concatenate([self.placed, np.zeros(extra, dtype=bool)])
        self.created = np.concatenate([self.created, np.full(extra, -1, dtype=np.int64)])
        self.n_updates = np.concatenate([self.n_updates, np.zeros(extra, dtype=np.int64)])
        if self.parts is not None:
            self.parts = self.parts.grown(L)

    def update_landmark(self, k: int, j: int, z: Array, landmark: int) -> None:
        """An update row of placed slot ``landmark`` (the gate may reject it)."""
        at = self.layout.at(landmark)
        rho = float(np.hypot(*(self.mean[0, at] - self.mean[0, :2])))
        if rho < LANDMARK_EPSILON:
            self._skip(k, j, z, f"estimate within {LANDMARK_EPSILON:g} m of landmark "
                       f"{landmark}'s estimate (range {rho:.3g} m): not linearisable")  # fmt: skip
            return
        if self.parts is not None:
            self._update_particles(k, j, z, landmark)
            return
        if self.ukf is not None:
            out = slam_ukf.landmark_update(self.layout, self.mean, self.cov, landmark, z[None],
                                           self.sensor, self.ukf)  # fmt: skip
        else:
            first = (self.first_robot, self.first_landmark[landmark][None]) if self.fej else None
            out = slam.landmark_update(self.layout, self.mean, self.cov, landmark, z[None],
                                       self.sensor, first)  # fmt: skip
        self._apply(k, j, z, out, landmark)

    def _from_bearings(self, k: int, landmark: int, z: Array) -> None:
        """A bearing-only sighting of unplaced slot ``landmark``: its first becomes the
        anchor's ray (a deferred row); a later one places the landmark where the rays
        cross, once the rule of filters/slam.py says the crossing is well defined."""
        var = float(self.sensor.noise_cov[0, 0])
        if not self.anchored[landmark]:
            self.mean, self.cov = slam.anchor_stack(self.layout, self.mean, self.cov,
                                                    landmark, z[None, 0], var)  # fmt: skip
            self.anchored[landmark] = True
            self.defer(k, z)
            return
        out = slam.place_from_bearings(self.layout, self.mean, self.cov, landmark,
                                       float(z[0]), var)  # fmt: skip
        if isinstance(out, str):
            self.defer(k, z)
            return
        self.anchored[landmark] = False
        self._placed(k, landmark, z, *out)

    def _update_particles(self, k: int, j: int, z: Array, landmark: int) -> None:
        """FastSLAM's update row of placed slot ``landmark``: the mixture's innovation and
        NIS first (the gate may reject it: nothing moves), then every particle's."""
        assert self.parts is not None and self.pf is not None
        inn = fastslam.innovation(self.parts, landmark, z[None], self.sensor)
        if not math.isfinite(float(inn.nis[0])):
            self._skip(k, j, z, NOT_PD)
            return
        info = UpdateInfo(z, inn.z_hat[0], inn.nu[0], inn.S[0], None, float(inn.nis[0]))
        self.infos.append(info)
        if info.nis > self.gates[j]:
            self.rejected.append(len(self.infos) - 1)
            self._set(self.mean, self.cov)
        else:
            self.parts, recovered = fastslam.update(self.parts, landmark, inn, self.sensor,
                                                    self.pf, [self.pf.rng])  # fmt: skip
            if recovered[0]:
                self._note(k, j)
            self.n_updates[landmark] += 1
            self._set(*fastslam.summary(self.parts, self.layout, self.placed[None]))
        self._keep_map(k)

    def _note(self, k: int, j: int) -> None:
        from beliefsim import _log
        from beliefsim.record.model import Skip

        _log.get(__name__).warning("k=%d sensor %d: %s", k, j, fastslam.RECOVERED)
        self.notes.append(Skip(k=k, sensor=j, reason=fastslam.RECOVERED))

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
        if self.parts is not None:  # each particle's landmark rides on its own pose
            robot = self.mean[:, : self.layout.r]
            self.parts = fastslam.place_fix(self.parts, landmark, fix, robot, self.bias_state,
                                            self.scale_state)  # fmt: skip
            placed = self.placed.copy()
            placed[landmark] = True
            return fastslam.summary(self.parts, self.layout, placed[None])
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
        if self.parts is not None:
            self._weigh_particles(k, j, z, model)
            return
        if self.ukf is not None:
            out = slam_ukf.update_block(
                self.layout, self.mean, self.cov, np.arange(r), model.h, model.residual,
                model.noise_cov, np.asarray(z, dtype=np.float64)[None], self.ukf,
            )  # fmt: skip
            self._apply(k, j, z, out, None)
            return
        H = np.asarray(model.H(xr))
        Hs = np.zeros((1, model.m, r))
        Hs[0, :, : H.shape[-1]] = H
        z_hat = np.asarray(model.h(xr), dtype=np.float64)
        nu = model.residual(np.asarray(z, dtype=np.float64), z_hat)
        out = slam.kalman_update_cols(self.layout, self.mean, self.cov, nu[None], z_hat[None],
                                      Hs, np.arange(r), model.noise_cov)  # fmt: skip
        self._apply(k, j, z, out, None)

    def _weigh_particles(self, k: int, j: int, z: Array, model: object) -> None:
        """FastSLAM's update row of a sensor of the robot alone: each particle weighed by
        N(z (-) h(x_i); 0, R), the particle filter's own update (the map goes with its
        particles when they are resampled)."""
        from beliefsim.filters.pf import moments

        assert self.parts is not None and self.pf is not None
        m = cast("MeasurementModel", model)
        X = self.parts.X
        N, P, r = X.shape
        Zi = np.asarray(m.h(X.reshape(N * P, r)), dtype=np.float64).reshape(N, P, -1)
        zz = np.asarray(z, dtype=np.float64)
        z_hat, spread = moments(Zi, np.exp(self.parts.logw), m.angular)
        S = spread + m.noise_cov
        nu = m.residual(zz[None], z_hat)
        Ls, ok = cholesky_where(S)
        if not ok[0]:
            self._skip(k, j, z, NOT_PD)
            return
        y = np.linalg.solve(Ls, nu[..., None])[..., 0]
        info = UpdateInfo(zz, z_hat[0], nu[0], S[0], None, float(np.sum(y * y)))
        self.infos.append(info)
        if info.nis > self.gates[j]:
            self.rejected.append(len(self.infos) - 1)
            self._set(self.mean, self.cov)
        else:
            d = m.residual(np.broadcast_to(zz, Zi.shape).copy(), Zi)
            Sr = np.broadcast_to(m.noise_cov, (N, P, len(zz), len(zz)))
            self.parts, recovered = fastslam.reweigh(
                self.parts, fastslam.gaussian_loglik(d, Sr), self.pf, [self.pf.rng]
            )
            if recovered[0]:
                self._note(k, j)
            self._set(*fastslam.summary(self.parts, self.layout, self.placed[None]))
        self._keep_map(k)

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
        m = self.mean[0, lay.at(0).start : lay.at(lay.slots).start].reshape(-1, 2).copy()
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

        if self.associator is not None and self.associator.order:
            # a report's rows in the order the associator processed its measurements
            upd = np.flatnonzero(tl.event == UPDATE)
            perm = np.arange(len(upd))
            for row, own in self.associator.order.items():
                perm[row] = own
            z, labels = tl.z.copy(), tl.landmark.copy()
            z[upd], labels[upd] = tl.z[upd[perm]], tl.landmark[upd[perm]]
            tl = replace(tl, z=z, landmark=labels)
        rec = super().record_rows(scenario, tl)
        event = rec.event.copy()
        upd = np.flatnonzero(tl.event == UPDATE)
        event[upd[self.new_rows]] = NEW_LANDMARK
        event[upd[self.deferred_rows]] = DEFERRED
        mine = (tl.sensor == self.j) & (tl.event == UPDATE)
        true_landmark = np.where(mine, tl.landmark, -1).astype(np.int64)
        lm = np.array(scenario.sensors[self.j].landmarks, dtype=np.float64).reshape(-1, 2)
        if self.associator is None:
            L = self.layout.slots
            landmark = rec.landmark.copy()
        else:  # the associator's ids; the data's or the truth's labels are true_landmark
            L = int(self.placed.sum())  # ids 0..L-1, in the order it placed them
            landmark = np.where(mine, -1, rec.landmark)
            ids = self.associator.ids
            if ids:
                landmark[upd[np.array(list(ids))]] = list(ids.values())
        # a rejected measurement is of no landmark of the filter's (SPEC): its id empty
        landmark[mine & (event == REJECTED)] = -1
        trace_k, trace_mean, trace_cov = self._trace(L)
        stands = None
        if self.associator is None:
            truth_map = lm if len(lm) == L else None
        else:
            stands = stands_for(trace_mean[-1], trace_cov[-1], lm if len(lm) else None,
                                landmark[mine], true_landmark[mine])  # fmt: skip
            truth_map = None
            if len(lm):
                truth_map = np.where((stands >= 0)[:, None], lm[np.maximum(stands, 0)], math.nan)
        return replace(
            rec,
            event=event,
            landmark=landmark,
            true_landmark=true_landmark,
            slam=MapRecord(
                nees_map=self.full.nees_map(
                    len(self.mean_l),
                    self.layout,
                    self.motion,
                    self.created[:L],
                    rec.truth,
                    truth_map,
                    L,
                ),
                trace_k=trace_k,
                trace_mean=trace_mean,
                trace_cov=trace_cov,
                created=self.created[:L].copy(),
                updates=self.n_updates[:L].copy(),
                truth=truth_map,
                stands_for=stands,
            ),
        )

    def _trace(self, L: int) -> tuple[NDArray[np.int64], Array, Array]:
        """The map after each report, over L slots (a grown state's earlier reports had
        fewer: their later slots unplaced, NaN)."""
        if not self.trace:
            return (np.zeros(1, dtype=np.int64), np.full((1, L, 2), math.nan),
                    np.full((1, L, 2, 2), math.nan))  # fmt: skip
        T = len(self.trace)
        mean, cov = np.full((T, L, 2), math.nan), np.full((T, L, 2, 2), math.nan)
        for i, (_, m, c) in enumerate(self.trace):
            a = min(L, len(m))
            mean[i, :a], cov[i, :a] = m[:a], c[:a]
        return np.array([t[0] for t in self.trace], dtype=np.int64), mean, cov

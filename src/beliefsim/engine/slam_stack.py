"""A chunk of EKF-SLAM runs for the numpy Monte Carlo engine (decision 0019): every run's
state padded to the map, each run's own landmarks placed when it first sees them.

The maths is ``filters/slam.py``'s, the functions ``beliefsim run`` calls with a stack
of one; this class adds only the engine's bookkeeping: which runs see a landmark
(``max_range``), which of them place it and which update it, which runs' gate rejects
the update. Each run keeps its own matrices (``np.matmul`` per run), so a run gets the
numbers it gets alone.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from beliefsim.filters import slam
from beliefsim.filters.base import StackUpdate
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.models.sensors import LANDMARK_EPSILON, RangeBearing
from beliefsim.scenarios.values import Scenario

Array = NDArray[np.float64]


class SlamStack:
    """N runs of EKF-SLAM: padded means (N, n), covariances (N, n, n), placed (N, L).
    ``mean`` and ``cov`` (the robot's block) are what the robot's statistics read."""

    def __init__(self, scenario: Scenario, N: int) -> None:
        j = scenario.slam_sensor
        assert j is not None
        self.j = j
        self.motion: MotionModel = scenario.filter_motion()
        r = len(scenario.state_names)
        self.layout = slam.MapLayout(r, scenario.map_slots(), self.motion.angular)
        L, n = self.layout.slots, self.layout.n
        self.full_mean = np.zeros((N, n))
        self.full_cov = np.zeros((N, n, n))
        self.full_mean[:, :r] = scenario.initial_mean()
        self.full_cov[:, :r, :r] = scenario.initial_covariance()
        f = scenario.filter
        self.sensor = RangeBearing(
            np.zeros(2), f.measurement_noise_scale * np.array(f.measurement_noise_cov[j])
        )
        self.fej = f.jacobians == "first_estimates"
        self.first_pose = self.full_mean[:, :2].copy()
        self.first_robot = self.full_mean[:, :r].copy()
        self.first_landmark = np.zeros((N, L, 2))
        self.placed = np.zeros((N, L), dtype=bool)
        truth = scenario.sensors[j].landmarks
        self.truth_map = np.array(truth, dtype=np.float64).reshape(L, 2)

    @property
    def mean(self) -> Array:
        out: Array = self.full_mean[:, : self.layout.r]
        return out

    @property
    def cov(self) -> Array:
        r = self.layout.r
        out: Array = self.full_cov[:, :r, :r]
        return out

    def predict(self, u: Array) -> None:
        first = self.first_pose if self.fej else None
        self.full_mean, self.full_cov = slam.predict_stack(
            self.layout, self.full_mean, self.full_cov, u, self.motion, first
        )
        self.first_pose = self.full_mean[:, :2].copy()
        self.first_robot = self.full_mean[:, : self.layout.r].copy()

    def update(
        self,
        z: Array,
        sensor: MeasurementModel,
        seen: NDArray[np.bool_] | None = None,
        gate: float = math.inf,
        sensor_index: int = 0,
        landmark: int = 0,
    ) -> Array:
        """Each run's measurement z (N, m) of sensor ``sensor_index`` (of ``landmark``);
        returns each run's NIS (NaN: placed the landmark now, out of view, skipped or
        rejected by the gate, all of which keep the prior but a placement)."""
        N = len(z)
        nis = np.full(N, math.nan)
        vis = np.ones(N, dtype=bool) if seen is None else np.asarray(seen, dtype=bool)
        if sensor_index != self.j:
            rows = np.flatnonzero(vis)
            if len(rows):
                out = self._robot_update(rows, z[rows], sensor)
                nis[rows] = self._keep(rows, out, gate)
            return nis
        new = np.flatnonzero(vis & ~self.placed[:, landmark])
        if len(new):
            m, c = slam.place_stack(self.layout, self.full_mean[new], self.full_cov[new],
                                    landmark, z[new], self.sensor)  # fmt: skip
            self.full_mean[new], self.full_cov[new] = m, c
            self.placed[new, landmark] = True
            self.first_landmark[new, landmark] = m[:, self.layout.at(landmark)]
        at = self.layout.at(landmark)
        old = vis & self.placed[:, landmark]
        old[new] = False
        rho = np.hypot(*(self.full_mean[:, at] - self.full_mean[:, :2]).T)
        rows = np.flatnonzero(old & (rho >= LANDMARK_EPSILON))  # else skipped, as one run
        if len(rows):
            first = (
                (self.first_robot[rows], self.first_landmark[rows, landmark]) if self.fej else None
            )
            out = slam.landmark_update(self.layout, self.full_mean[rows], self.full_cov[rows],
                                       landmark, z[rows], self.sensor, first)  # fmt: skip
            nis[rows] = self._keep(rows, out, gate)
        return nis

    def _robot_update(
        self, rows: NDArray[np.intp], z: Array, model: MeasurementModel
    ) -> StackUpdate:
        r = self.layout.r
        xr = self.full_mean[rows, :r]
        H = np.asarray(model.H(xr))
        Hs = np.zeros((len(rows), model.m, r))
        Hs[:, :, : H.shape[-1]] = H
        z_hat = np.asarray(model.h(xr), dtype=np.float64)
        nu = model.residual(np.asarray(z, dtype=np.float64), z_hat)
        return slam.kalman_update_cols(self.layout, self.full_mean[rows], self.full_cov[rows],
                                       nu, z_hat, Hs, np.arange(r), model.noise_cov)  # fmt: skip

    def _keep(self, rows: NDArray[np.intp], out: StackUpdate, gate: float) -> Array:
        """Take each run's posterior where applied and not above the gate; its NIS."""
        keep = out.applied & ~(out.nis > gate)
        take = rows[keep]
        self.full_mean[take] = out.mean[keep]
        self.full_cov[take] = out.cov[keep]
        return np.where(keep, out.nis, math.nan)

    def map_errors(self, x: Array) -> tuple[Array, NDArray[np.int64], Array, NDArray[np.int64]]:
        """At a step's end, with the truth's robot states x (N, r): each run's NEES of its
        whole state, its dof, the sum of its placed landmarks' squared errors and how
        many are placed."""
        lay = self.layout
        N = len(x)
        err = np.empty_like(self.full_mean)
        err[:, : lay.r] = self.motion.residual(x, self.full_mean[:, : lay.r])
        lm_err = self.truth_map[None] - self.full_mean[:, lay.r :].reshape(N, -1, 2)
        err[:, lay.r :] = lm_err.reshape(N, -1)
        out = np.full(N, math.nan)
        patterns, which = np.unique(self.placed, axis=0, return_inverse=True)
        for p, pattern in enumerate(patterns):
            rows = np.flatnonzero(which.ravel() == p)
            out[rows] = slam.map_nees(lay, err[rows], self.full_cov[rows], pattern)
        count = self.placed.sum(axis=1)
        sq = np.where(self.placed, np.sum(lm_err * lm_err, axis=2), 0.0).sum(axis=1)
        return out, lay.r + 2 * count, sq, count

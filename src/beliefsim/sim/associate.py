"""A SLAM run's reports whose landmarks are not labelled (``association`` nearest or
jcbb; SPEC, "Build the map"; decision 0022): which placed landmark each measurement
is of, and the rule for new ones.

Each report, in order:

1. The candidates: the placed landmarks whose estimate is within ``max_range`` (plus
   three standard deviations of the landmark and of the robot's position) of the
   robot's estimate, found by a k-d tree over the map (scipy's cKDTree), so a report's
   cost grows with the landmarks near the robot, not with the map.
2. Each measurement's squared Mahalanobis distance to each candidate (S = H P H^T + R
   on the robot's and the landmark's columns); ``filters/association.py`` pairs them
   (nearest neighbour or JCBB at ``association_gate``), one measurement per landmark.
3. A paired measurement updates its landmark (the sensor's own ``gate`` may still
   reject it). An unpaired one within ``new_landmark_gate`` of a candidate is
   ambiguous: rejected, neither merged into its neighbour nor made a duplicate of it.
   One that fits nothing is a sighting of a tentative landmark: the tentative it
   matches (its position from the inverse observation, within association_gate on two
   degrees of freedom, each tentative matched once per report), or a new one. A
   tentative seen ``confirm_sightings`` times within ``confirm_within`` reports of its
   first sighting enters the state from its latest sighting (its earlier rows stay
   ``deferred``, with its id); one that is not, is forgotten (its rows keep no id), which
   is what keeps clutter out of the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from beliefsim.filters.association import Joint, ambiguous, individual, jcbb, nearest
from beliefsim.metrics import chi2_quantile
from beliefsim.models.sensors import LANDMARK_EPSILON, RangeBearing
from beliefsim.scenarios.values import SensorSpec

if TYPE_CHECKING:
    from beliefsim.sim.mapping import SlamRun
    from beliefsim.sim.runner import FilterRun

Array = NDArray[np.float64]
Ints = NDArray[np.int64]


@dataclass(eq=False)
class Tentative:
    """A landmark seen but not in the state yet: its latest position estimate and its
    covariance, how many sightings, the report of the first, the rows (infos) of each."""

    position: Array
    cov: Array
    first_report: int
    #: the robot's position variance (trace) at the latest sighting
    robot_var: float
    rows: list[int] = field(default_factory=list)


class Associator:
    """The association of one SLAM sensor's reports, and the ids it gave each row."""

    def __init__(self, spec: SensorSpec, sensor: RangeBearing | object) -> None:
        assert isinstance(sensor, RangeBearing)
        self.sensor = sensor
        self.kind = spec.association
        self.gate = spec.association_gate
        m = len(spec.measurement_names)
        self.m = m
        self.bound = chi2_quantile(spec.association_gate, m)
        self.bound_new = chi2_quantile(spec.new_landmark_gate, m)
        self.bound_tentative = chi2_quantile(spec.association_gate, 2)
        self.confirm = spec.confirm_sightings
        self.within = spec.confirm_within
        self.max_range = spec.max_range
        self.reports = 0
        self.tentatives: list[Tentative] = []
        #: the filter's landmark id of each row (index into the run's infos) that has one
        self.ids: dict[int, int] = {}
        #: rows processed out of the report's order: row -> the measurement's own row
        self.order: dict[int, int] = {}

    def report(self, run: SlamRun, k: int, zs: Array) -> None:
        self.reports += 1
        self.tentatives = [t for t in self.tentatives
                           if self.reports - t.first_report < self.within]  # fmt: skip
        start = len(run.infos)  # the report's first update row
        pending = list(range(len(zs)))
        matched: set[int] = set()
        for again in (False, True):
            pick, d2, cands = self._pair(run, zs[pending])
            unsure = ambiguous(pick, d2, self.bound)
            sure = [p for p, c, u in zip(pending, pick.tolist(), unsure.tolist(), strict=True)
                    if c >= 0 and not u]  # fmt: skip
            for p, c, u in zip(pending, pick.tolist(), unsure.tolist(), strict=True):
                if c >= 0 and not u:
                    self._row(run, start, p)
                    self.ids[len(run.infos)] = int(cands[c])
                    run.update_landmark(k, run.j, zs[p], int(cands[c]))
            rest = [i for i, p in enumerate(pending) if p not in sure]
            if not again and sure and rest:  # the rest, against the updated belief
                pending = [pending[i] for i in rest]
                continue
            for i in rest:
                p = pending[i]
                self._row(run, start, p)
                if d2.shape[1] and float(d2[i].min()) <= self.bound_new:
                    run.reject(k, run.j, zs[p])  # fits a landmark, but not for sure
                else:
                    self._sighting(run, k, zs[p], matched)
            return

    def _row(self, run: SlamRun, start: int, p: int) -> None:
        """The next row is the report's measurement p (rows follow the order they were
        processed in: steps.csv lists them so)."""
        if len(run.infos) != start + p:
            self.order[len(run.infos)] = start + p

    def _pair(self, run: SlamRun, zs: Array) -> tuple[Ints, Array, NDArray[np.intp]]:
        """Each measurement's candidate (index into the ids returned) or -1, the
        distances d2 (M, C), the candidates' landmark ids."""
        cands, z_hat, Hs, cols, S = self._candidates(run)
        M = len(zs)
        if not len(cands):
            return np.full(M, -1, dtype=np.int64), np.zeros((M, 0)), cands
        nu_all = np.stack([self.sensor.residual(np.broadcast_to(z, z_hat.shape).copy(), z_hat)
                           for z in zs])  # fmt: skip
        d2 = individual(nu_all, S)
        if self.kind == "nearest":
            return nearest(d2, self.bound), d2, cands
        joint = Joint(nu_all, list(Hs), cols, run.cov[0], self.sensor.noise_cov)
        return jcbb(d2, self.gate, self.m, joint), d2, cands

    def _candidates(
        self, run: SlamRun
    ) -> tuple[NDArray[np.intp], Array, Array, list[NDArray[np.intp]], Array]:
        """The placed landmarks the robot may see: their ids, predicted measurements
        (C, m), Jacobians on the robot's and their own columns (C, m, r + 2), those
        columns, and S (C, m, m)."""
        lay = run.layout
        r = lay.r
        mean, P = run.mean[0], run.cov[0]
        ids = np.flatnonzero(run.placed)
        pos = mean[lay.r :].reshape(-1, 2)[ids]
        if len(ids) and self.max_range is not None:
            var = np.diagonal(P)[lay.r :].reshape(-1, 2).sum(axis=1)[ids]
            spread = np.sqrt(np.trace(P[:2, :2]) + var)
            reach = self.max_range + 3.0 * float(spread.max())
            near = cKDTree(pos).query_ball_point(mean[:2], reach)
            ids = ids[np.sort(np.asarray(near, dtype=np.intp))]
            pos = mean[lay.r :].reshape(-1, 2)[ids]
        rho = np.hypot(pos[:, 0] - mean[0], pos[:, 1] - mean[1])
        keep = rho >= LANDMARK_EPSILON  # a robot on a landmark's estimate: not linearisable
        ids, pos = ids[keep], pos[keep]
        C = len(ids)
        xr = np.broadcast_to(mean[:r], (C, r))
        z_hat = self.sensor.h_at(xr, pos)
        Hr = self.sensor.H_at(xr, pos)
        Hs = np.concatenate([Hr, -Hr[:, :, :2]], axis=2)
        cols = [np.r_[0:r, lay.at(j).start : lay.at(j).stop].astype(np.intp) for j in ids.tolist()]
        S = np.empty((C, self.m, self.m))
        for c in range(C):
            Pc = P[np.ix_(cols[c], cols[c])]
            S[c] = Hs[c] @ Pc @ Hs[c].T + self.sensor.noise_cov
        return ids, z_hat, Hs, cols, S

    def _sighting(self, run: SlamRun, k: int, z: Array, matched: set[int]) -> None:
        """A measurement that fits no landmark of the state: a tentative's sighting."""
        lay = run.layout
        xr = run.mean[:, : lay.r]
        M, _, Gz = self.sensor.place(xr, z[None])
        cov = (Gz @ self.sensor.noise_cov @ Gz.swapaxes(1, 2))[0]
        robot_var = float(np.trace(run.cov[0, :2, :2]))
        best, best_d2 = -1, math.inf
        for i, t in enumerate(self.tentatives):
            if i in matched:
                continue
            # two sightings differ by their measurements' noise and by the robot's drift
            # between them (its error then and now are nearly the same otherwise)
            drift = max(0.0, robot_var - t.robot_var) / 2.0
            d = M[0] - t.position
            d2 = float(d @ np.linalg.solve(t.cov + cov + drift * np.eye(2), d))
            if d2 <= self.bound_tentative and d2 < best_d2:
                best, best_d2 = i, d2
        if best < 0:
            self.tentatives.append(Tentative(M[0], cov, self.reports, robot_var))
            best = len(self.tentatives) - 1
        t = self.tentatives[best]
        matched.add(best)
        t.position, t.cov, t.robot_var = M[0], cov, robot_var
        if len(t.rows) + 1 < self.confirm:
            t.rows.append(len(run.infos))
            run.defer(k, z)
            return
        landmark = int(run.placed.sum())  # ids in the order the filter creates them
        for row in t.rows:
            self.ids[row] = landmark
        self.ids[len(run.infos)] = landmark
        run.place(k, landmark, z)
        del self.tentatives[best]
        # indices after ``best`` moved down by one: the matched set refers to the old ones
        shifted = {i - 1 if i > best else i for i in matched if i != best}
        matched.clear()
        matched.update(shifted)


#: a landmark stands for the truth's landmark only within "3 sigma": the chi-square
#: (2 dof) quantile of the probability of three standard deviations in one dimension
THREE_SIGMA_CHI2 = chi2_quantile(0.9973002039367398, 2)


def stands_for(
    mean: Array, cov: Array, truth: Array | None, ids: NDArray[np.int64], labels: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Which of the truth's landmarks each of the filter's (L) stands for, -1: none. With
    the truth's map (T, 2): a minimum-cost assignment (scipy's linear_sum_assignment) on
    the squared Mahalanobis distance of each estimate (mean (L, 2), cov (L, 2, 2)) to each
    true landmark, pairs beyond THREE_SIGMA_CHI2 not allowed; without (a data run with
    labels only): the label most of its measurements have (``ids`` the filter's landmark
    of each measurement, ``labels`` the truth's or the data's; ties: the smaller label)."""
    from scipy.optimize import linear_sum_assignment

    L = len(mean)
    out = np.full(L, -1, dtype=np.int64)
    if truth is None:
        for j in range(L):
            mine = labels[(ids == j) & (labels >= 0)]
            if len(mine):
                out[j] = int(np.argmax(np.bincount(mine)))
        return out
    if L == 0 or len(truth) == 0:
        return out
    d = truth[None, :, :] - mean[:, None, :]  # (L, T, 2)
    ok = np.isfinite(mean[:, 0])
    d2 = np.full((L, len(truth)), math.inf)
    d2[ok] = np.einsum("ltk,lkq,ltq->lt", d[ok], np.linalg.inv(cov[ok]), d[ok])
    allowed = d2 <= THREE_SIGMA_CHI2
    cost = np.where(allowed, d2, 1e12)
    rows, cols = linear_sum_assignment(cost)
    for a, b in zip(rows.tolist(), cols.tolist(), strict=True):
        if allowed[a, b]:
            out[a] = b
    return out


class KnownMapAssociator:
    """Localisation with unlabelled landmarks: which landmark of the known map each
    measurement of a report is of, from the filter's Gaussian belief (its mean and
    covariance: the EKF's, the UKF's, the particle cloud's moments), each landmark's
    model linearised there; a measurement paired with none is rejected."""

    def __init__(self, spec: SensorSpec) -> None:
        self.kind = spec.association
        self.gate = spec.association_gate
        self.m = len(spec.measurement_names)
        self.bound = chi2_quantile(spec.association_gate, self.m)
        self.max_range = spec.max_range
        self.map = np.array(spec.landmarks, dtype=np.float64).reshape(-1, 2)
        self.tree = cKDTree(self.map)
        #: the landmark of each row (index into the run's infos) paired with one
        self.ids: dict[int, int] = {}

    def report(self, run: FilterRun, k: int, j: int, zs: Array) -> None:
        mean, P = run.belief.mean, run.belief.cov
        n = len(mean)
        ids = np.arange(len(self.map))
        if self.max_range is not None:
            reach = self.max_range + 3.0 * math.sqrt(float(np.trace(P[:2, :2])))
            ids = np.sort(np.asarray(self.tree.query_ball_point(mean[:2], reach), dtype=np.intp))
        models = [run.models[j][c] for c in ids.tolist()]
        keep = [c for c, model in enumerate(models) if model.singularity(mean) is None]
        ids, models = ids[keep], [models[c] for c in keep]
        C, M = len(ids), len(zs)
        z_hat = [np.asarray(model.h(mean), dtype=np.float64) for model in models]
        H = [np.asarray(model.H(mean), dtype=np.float64)[:, :n] for model in models]
        R = models[0].noise_cov if models else np.eye(self.m)
        nu = np.zeros((M, C, self.m))
        for i, z in enumerate(zs):
            for c, model in enumerate(models):
                nu[i, c] = model.residual(np.asarray(z, dtype=np.float64), z_hat[c])
        d2 = individual(nu, np.array([h @ P @ h.T + R for h in H])) if C else np.zeros((M, 0))
        if self.kind == "nearest":
            pick = nearest(d2, self.bound)
        else:
            every = np.arange(n, dtype=np.intp)
            pick = jcbb(d2, self.gate, self.m, Joint(nu, H, [every] * C, P, R))
        for i, z in enumerate(zs):
            if pick[i] >= 0:
                self.ids[len(run.infos)] = int(ids[pick[i]])
                run.update(k, j, z, int(ids[pick[i]]))
            else:
                run.reject(k, j, z)

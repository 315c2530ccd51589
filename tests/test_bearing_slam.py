"""Bearing-only SLAM (decision 0028): a landmark's first sighting joins the state as an
anchor ray, a later one places it where the two rays cross. Checked here against what
the test computes itself: the crossing and its Jacobians by a triangulation written
here and finite differences, the placed covariance against a Monte Carlo of the joint
state and the bearing's noise, the rule's three refusals, consistency where the model
is nearly linear, and the preset run with its smoother.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from beliefsim.filters import slam
from beliefsim.record.model import DEFERRED, NEW_LANDMARK
from beliefsim.record.reader import load_run
from beliefsim.scenarios import load
from beliefsim.sim.runner import run
from conftest import assert_refused

BEARING = ['sensors[0].type="bearing"', "sensors[0].noise_cov=[[0.0003]]"]


def triangulate(ax: float, ay: float, phi_a: float, px: float, py: float, phi: float):
    """The test's own crossing: p_a + s u_a = p + t u, solved for (s, t) as a 2x2 system."""
    A = np.array([[math.cos(phi_a), -math.cos(phi)], [math.sin(phi_a), -math.sin(phi)]])
    s, t = np.linalg.solve(A, np.array([px - ax, py - ay]))
    return np.array([ax + s * math.cos(phi_a), ay + s * math.sin(phi_a)]), s, t


def test_the_crossing_and_its_jacobians_equal_a_triangulation_written_here() -> None:
    anchor = np.array([1.0, -2.0, 0.9])
    x = np.array([6.0, 1.5, 2.1, 0.3])  # a fourth state (a bias) the crossing does not read
    beta = 0.55
    c = slam.cross_rays(anchor, x, beta)

    def M_of(v: np.ndarray) -> np.ndarray:  # v = (ax, ay, phi_a, px, py, theta, beta)
        return triangulate(v[0], v[1], v[2], v[3], v[4], v[5] + v[6])[0]

    v0 = np.array([*anchor, *x[:3], beta])
    M, s, t = triangulate(*anchor, x[0], x[1], x[2] + beta)
    np.testing.assert_allclose(c.M, M, rtol=0, atol=1e-12)
    assert math.isclose(c.depth_anchor, s, abs_tol=1e-12)
    assert math.isclose(c.depth, t, abs_tol=1e-12)
    h = 1e-6
    J = np.column_stack([(M_of(v0 + h * e) - M_of(v0 - h * e)) / (2 * h) for e in np.eye(len(v0))])
    np.testing.assert_allclose(c.G_anchor, J[:, :3], rtol=0, atol=1e-7)
    np.testing.assert_allclose(c.G_x[:, :3], J[:, 3:6], rtol=0, atol=1e-7)
    np.testing.assert_allclose(c.G_x[:, 3], 0.0)
    np.testing.assert_allclose(c.G_bearing, J[:, 6], rtol=0, atol=1e-7)
    assert math.isclose(c.parallax, abs(x[2] + beta - anchor[2]), abs_tol=1e-12)


def _joint_state(rng: np.random.Generator) -> tuple[slam.MapLayout, np.ndarray, np.ndarray]:
    """A state of r = 3, one landmark placed (slot 0) and anchor 1 set, all correlated:
    the anchor's ray from (0, 0) at 0.6 rad, the robot at (6, 1) heading 2.0 rad."""
    lay = slam.MapLayout(3, 2, (False, False, True), anchors=2)
    mean = np.zeros(lay.n)
    mean[:3] = [6.0, 1.0, 2.0]
    mean[lay.at(0)] = [3.0, 7.0]
    mean[lay.anchor_at(1)] = [0.0, 0.0, 0.6]
    lm, anc = lay.at(0), lay.anchor_at(1)
    live = np.r_[0:3, lm.start : lm.stop, anc.start : anc.stop]
    A = rng.normal(size=(len(live), len(live))) * 0.005
    cov = np.zeros((lay.n, lay.n))
    cov[live[:, None], live[None, :]] = A @ A.T + 2e-5 * np.eye(len(live))
    return lay, mean, cov


def test_the_placed_landmark_has_the_covariance_of_a_monte_carlo_of_its_crossing() -> None:
    """Draw the joint state (robot, a landmark, the anchor) and the bearing's noise, cross
    each draw's rays with the test's own triangulation: the sample mean, covariance and
    cross-covariances of M match the placed ones (nearly linear: small covariances),
    within 5 standard errors; the anchor leaves the state."""
    rng = np.random.default_rng(3)
    lay, mean, cov = _joint_state(rng)
    cov = 0.1 * cov  # at the full covariance the crossing's curvature shows: M's own block 2% off
    beta, var = 1.05 - 2.0, 1e-5  # the robot's ray points at 1.05 rad: about 25 degrees apart
    out = slam.place_from_bearings(lay, mean[None], cov[None], 1, beta, var)
    assert not isinstance(out, str), out
    new_mean, new_cov = out[0][0], out[1][0]
    at, anc = lay.at(1), lay.anchor_at(1)
    np.testing.assert_array_equal(new_mean[anc], 0.0)
    np.testing.assert_array_equal(new_cov[anc, :], 0.0)
    np.testing.assert_array_equal(new_cov[:, anc], 0.0)
    keep = np.r_[0:3, lay.at(0).start : lay.at(0).stop]
    kk = (keep[:, None], keep[None, :])
    np.testing.assert_array_equal(new_cov[kk], cov[kk])

    n = 200_000
    X = rng.multivariate_normal(mean, cov, size=n, method="eigh")
    b = beta + rng.normal(scale=math.sqrt(var), size=n)
    a = X[:, anc]
    phi_a, phi = a[:, 2], X[:, 2] + b
    # the crossing of every draw, vectorised: the same 2x2 solve by Cramer's rule
    det = -np.cos(phi_a) * np.sin(phi) + np.sin(phi_a) * np.cos(phi)
    wx, wy = X[:, 0] - a[:, 0], X[:, 1] - a[:, 1]
    s = (-wx * np.sin(phi) + wy * np.cos(phi)) / det
    M = np.column_stack([a[:, 0] + s * np.cos(phi_a), a[:, 1] + s * np.sin(phi_a)])
    both = np.r_[at.start : at.stop, keep]
    got = new_cov[both[:, None], both[None, :]]
    sd = np.sqrt(np.diag(got))
    # the linearised crossing against the draws': the mean within 5% of M's standard
    # deviation, the covariances with M within 1.5% of sd_i sd_j (5 times the sampling
    # error sqrt(2 / n); measured at most 0.5%)
    np.testing.assert_array_less(np.abs(M.mean(axis=0) - new_mean[at]), 0.05 * sd[:2])
    ref = np.cov(np.column_stack([M, X[:, keep]]).T)
    np.testing.assert_array_less(np.abs(ref - got)[:2], 0.015 * np.outer(sd, sd)[:2])


def test_the_rule_waits_for_parallax_a_crossing_ahead_and_a_small_depth_error() -> None:
    rng = np.random.default_rng(3)
    lay, mean, cov = _joint_state(rng)

    def why(beta: float, scale: float = 1.0) -> str | tuple:
        return slam.place_from_bearings(lay, mean[None], scale * cov[None], 1, beta, 1e-4)

    # the robot at (6, 1) looks along the anchor's own direction: parallel rays
    assert "degrees, below 3" in str(why(0.6 - 2.0))
    # it looks away from where the anchor's ray runs: they cross behind it
    assert str(why(1.05 - 2.0 + math.pi)).startswith("the rays do not meet ahead")
    # the same crossing with the state 400 times less certain: too uncertain in depth
    assert "depth's standard deviation" in str(why(1.05 - 2.0, 400.0))
    assert not isinstance(why(1.05 - 2.0), str)


def test_the_anchor_is_the_pose_and_the_bearing_with_their_correlations() -> None:
    rng = np.random.default_rng(5)
    lay, mean, cov = _joint_state(rng)
    m2, c2 = slam.anchor_stack(lay, mean[None], cov[None], 0, np.array([0.4]), 0.02)
    anc = lay.anchor_at(0)
    np.testing.assert_allclose(m2[0, anc], [6.0, 1.0, 2.4])
    expect = cov[:3, :3] + np.diag([0.0, 0.0, 0.02])
    np.testing.assert_allclose(c2[0, anc, anc], expect, rtol=0, atol=0)
    others = np.setdiff1d(np.arange(lay.n), np.arange(anc.start, anc.stop))
    np.testing.assert_array_equal(c2[0, anc][:, others], cov[:3][:, others])
    np.testing.assert_array_equal(c2[0, others][:, anc], cov[others][:, :3])


def test_nearly_linear_bearing_only_slam_is_consistent() -> None:
    """Noise 100x smaller than the preset's: the sum over 30 runs of the whole state's
    NEES at the end is chi-square with the sum of their dofs. It fails (806 against 510
    dofs) when the anchor keeps no correlation with the robot and the map."""
    small = ['sensors[0].type="bearing"', "sensors[0].noise_cov=[[0.000003]]",
             "motion.noise_cov=[[0.001,0.0],[0.0,0.0001]]", "steps=400"]  # fmt: skip
    base = load("slam", small)
    whole, dof, robot = [], [], []
    for s in range(30):
        rec = run(base.with_seed(s))
        assert rec.slam is not None
        whole.append(rec.slam.nees_map[-1])
        dof.append(3 + 2 * int(rec.slam.placed.sum()))
        robot.append(rec.nees[-1])
    lo, hi = chi2.ppf([0.0005, 0.9995], sum(dof))
    assert lo < sum(whole) < hi, (sum(whole), sum(dof))
    lo3, hi3 = chi2.ppf([0.0005, 0.9995], 3 * len(robot))
    assert lo3 < sum(robot) < hi3
    assert min(dof) >= 3 + 2 * 6  # most of the first loop's landmarks are placed


def test_the_preset_with_a_bearing_sensor_builds_its_map(cli, tmp_path) -> None:
    """The CLI's run: each landmark's sightings wait as deferred rows until one places it;
    the record reads back; the smoother (GTSAM's bearing factors) writes its map."""
    res = cli("run", "slam", *(a for s in BEARING for a in ("--set", s)), "--seed", "0",
              "--smooth", "--out", str(tmp_path / "out"))  # fmt: skip
    assert res.code == 0, res.err
    rec = load_run(tmp_path / "out")
    assert rec.slam is not None
    placed = rec.slam.placed
    assert placed.sum() == 9  # measured: 3 of the 12 never cross well enough
    for j in np.flatnonzero(placed).tolist():
        rows = np.flatnonzero(rec.landmark == j)
        events = rec.event[rows]
        first = int(np.flatnonzero(events == NEW_LANDMARK)[0])
        assert first >= 1 and (events[:first] == DEFERRED).all()
    assert (tmp_path / "out" / "smoothed_map.csv").exists()
    assert "smoothed (full SLAM" in res.out


@pytest.mark.parametrize("kind", ["ukf", "pf"])
def test_bearing_only_slam_needs_the_ekf(kind: str, cli, tmp_path) -> None:
    res = cli("run", "slam", *(a for s in BEARING for a in ("--set", s)),
              "--filter", kind, "--out", str(tmp_path / "out"))  # fmt: skip
    assert_refused(res, "filter.type", "expected ekf with a bearing sensor", tmp_path / "out")

"""Range-only landmarks in SLAM (decision 0020): where buffered ranges place a landmark
(against the geometry, with the test's own numbers), when they refuse to, the range
scale's Jacobian, the standing-still update of the turn bias against its scalar Kalman
formula, and a Plaza2 SLAM record: deferred rows, placement, a byte-for-byte rerun."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from beliefsim.filters import slam
from beliefsim.models.sensors import RangeOnly

PLAZA = Path(__file__).resolve().parents[1] / "examples" / "plaza2" / "data"


def _ranges(M: np.ndarray, P: np.ndarray, bias: float, scale: float, sd: float, seed: int):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    return (1 + scale) * np.hypot(*(M - P).T) + bias + sd * rng.standard_normal(len(P))


def test_ranges_from_a_turning_path_locate_the_landmark() -> None:
    # an L: 30 m east then 20 m north, a sighting every metre; the landmark off to the side
    P = np.array([[t, 0.0] for t in range(30)] + [[30.0, t] for t in range(20)], dtype=float)
    M = np.array([12.0, 17.0])
    z = _ranges(M, P, 2.0, 0.05, 0.5, 1)
    fix = slam.locate_from_ranges(P, z, 2.0, 0.05, 0.5)
    assert isinstance(fix, slam.RangeFix)
    sd = np.sqrt(np.linalg.eigvalsh(fix.cov))
    assert np.hypot(*(fix.M - M)) < 4 * sd.max()  # within its own uncertainty
    assert sd.max() < 0.5
    # dM/db: a bias read too high by db pushes every range out: M moves away from the path
    eps = 1e-3
    moved = slam.locate_from_ranges(P, z, 2.0 - eps, 0.05, 0.5)
    assert isinstance(moved, slam.RangeFix)
    np.testing.assert_allclose((moved.M - fix.M) / -eps, fix.d_bias, rtol=0.05, atol=0.02)


def test_a_straight_path_or_few_sightings_do_not_place_it() -> None:
    P = np.array([[t, 0.0] for t in range(40)], dtype=float)  # a line: the mirror fits too
    z = _ranges(np.array([12.0, 17.0]), P, 0.0, 0.0, 0.5, 2)
    why = slam.locate_from_ranges(P, z, 0.0, 0.0, 0.5)
    assert isinstance(why, str) and "spread" in why
    why = slam.locate_from_ranges(P[:10], z[:10], 0.0, 0.0, 0.5)
    assert isinstance(why, str) and f"below {slam.MIN_SIGHTINGS}" in why


def test_the_scaled_range_jacobian_matches_finite_differences() -> None:
    m = RangeOnly(np.zeros(2), np.array([[0.25]]), bias_state=3, scale_state=4)
    x = np.array([1.0, -2.0, 0.3, 1.5, 0.07])
    M = np.array([10.0, 5.0])
    J = m.H_at(x, M)[0]
    num = np.array([(m.h_at(x + d, M) - m.h_at(x - d, M))[0] / 2e-6 for d in 1e-6 * np.eye(5)])
    np.testing.assert_allclose(J, num, atol=1e-8)
    assert m.h_at(x, M)[0] == pytest.approx(1.07 * math.hypot(9.0, 7.0) + 1.5, rel=1e-14)


def test_standing_still_measures_the_turn_bias() -> None:
    """A scalar Kalman update written here: z = dtheta, h = b dt, R = the turn floor^2."""
    from beliefsim.models.odometry import Odometry
    from beliefsim.models.turn_bias import TurnBiased

    dt, floor = 0.1, 1e-3
    motion = TurnBiased(Odometry(dt, np.eye(2), 0.05, 0.05, 0.01, (1e-4, floor)), 1e-8, 0.05)
    lay = slam.MapLayout(4, 1, motion.angular)
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    cov = (A @ A.T)[None] * 1e-3
    cov[0, 4:, :] = cov[0, :, 4:] = 0.0  # the landmark slot not placed
    mean = np.array([[1.0, 2.0, 0.3, 0.004, 0.0, 0.0]])
    u = np.array([0.001, -0.0007])  # 1 mm in 0.1 s: standing still
    assert motion.standing(u) and not motion.standing(np.array([0.02, 0.0]))
    got_m, got_P = slam.still_update(lay, mean, cov, u, motion)
    P = cov[0]
    H = np.zeros(6)
    H[3] = dt
    S = H @ P @ H + floor**2
    K = P @ H / S
    want_m = mean[0] + K * (-0.0007 - dt * 0.004)
    want_P = P - np.outer(K, K) * S
    np.testing.assert_allclose(got_m[0], want_m, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got_P[0], want_P, rtol=1e-9, atol=1e-15)
    assert np.all(got_P[0, 4:, :] == 0.0)  # the unplaced slot stays out


def test_a_plaza2_slam_record_defers_then_places_and_reruns_byte_for_byte(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "slam"
    args = ["run", str(PLAZA), "--set", "sensors[0].estimate_landmarks=true"]
    assert cli(*args, "--out", str(out)).code == 0
    text = (out / "steps.csv").read_text()
    events = [line.split(",")[2] for line in text.splitlines()[1:]]
    assert events.count("new_landmark") == 4
    first_new = events.index("new_landmark")
    assert events[:first_new].count("deferred") >= slam.MIN_SIGHTINGS
    again = tmp_path / "again"
    assert cli("run", str(out), "--out", str(again)).code == 0
    for name in ("steps.csv", "summary.json", "map.csv", "map_trace.csv", "scenario.toml"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name

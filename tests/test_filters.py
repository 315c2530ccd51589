"""Filter oracles: a KF written in the test, the Riccati steady state, Loewner order."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from beliefsim.filters import EKF, KF, Belief
from beliefsim.gaussian import is_psd
from beliefsim.models import DiffDrive, LinearMotion, LinearSensor, RangeBearing
from beliefsim.record.model import PREDICT, UPDATE
from beliefsim.scenarios import load
from beliefsim.sim import make_streams, run_filter, simulate
from conftest import preset_run


def test_kf_and_ekf_on_q1_equal_a_kalman_filter_written_here() -> None:
    """q1's KF (and the EKF, which is the same update) against a Kalman filter written
    in this test from the SPEC's q1 (its own A, B, Q, C, R; explicit inverse, the
    textbook covariance update), fed the record's controls and measurements."""
    sc = load("q1", seed=3)
    sim = simulate(sc)
    a = run_filter(sc, sim, KF())
    b = run_filter(sc, sim, EKF())
    T, r = 1.0 / 8.0, 0.1
    B = np.full((2, 2), r * T / 2.0)
    Q = T * T * np.diag([0.1, 0.15])
    C = np.array([[1.0, 0.0], [0.0, 2.0]])
    R = np.diag([0.05, 0.075])
    x, P = np.zeros(2), np.zeros((2, 2))
    for e in range(1, len(a.k)):
        if a.event[e] == PREDICT:
            x, P = x + B @ a.u[e], P + Q
        else:
            assert a.event[e] == UPDATE
            S = C @ P @ C.T + R
            K = P @ C.T @ np.linalg.inv(S)
            nu = a.z[e] - C @ x
            x, P = x + K @ nu, (np.eye(2) - K @ C) @ P
            assert a.nis[e] == pytest.approx(nu @ np.linalg.inv(S) @ nu, rel=1e-10)
        np.testing.assert_allclose(a.mean[e], x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.cov[e], P, rtol=0, atol=1e-12)
    for key in ("mean", "cov", "nis"):
        np.testing.assert_array_equal(getattr(b, key), getattr(a, key))
    assert np.any(a.mean != 0)


def _lifted_riccati(sc) -> tuple[np.ndarray, np.ndarray]:
    """Prior and posterior of the 8-step lifted system's DARE (A = I here, so Phi = I)."""
    m = sc.filter_motion()
    s = sc.filter_sensors()[0]
    every = sc.sensors[0].every
    A = np.asarray(m.A)
    Phi = np.linalg.matrix_power(A, every)
    Q8 = sum(
        np.linalg.matrix_power(A, i)
        @ m.Q(np.zeros(2), np.zeros(2))
        @ np.linalg.matrix_power(A, i).T
        for i in range(every)
    )
    C, R = np.asarray(s.C), s.noise_cov
    prior = scipy.linalg.solve_discrete_are(Phi.T, C.T, Q8, R)
    S = C @ prior @ C.T + R
    post = prior - prior @ C.T @ np.linalg.solve(S, C @ prior)
    return prior, post


def test_q1_periodic_steady_state_is_the_lifted_riccati_solution() -> None:
    rec = preset_run("q1")
    prior, post = _lifted_riccati(rec.scenario)
    last_update = rec.updates()[-1]
    assert rec.k[last_update] == 800
    assert rec.event[last_update - 1] == PREDICT
    np.testing.assert_allclose(rec.cov[last_update - 1], prior, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.cov[last_update], post, rtol=0, atol=1e-9)
    # and it is not trivially satisfied: the first prior is far from it
    assert np.abs(rec.cov[rec.updates()[0] - 1] - prior).max() > 1e-3


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_every_update_shrinks_the_covariance(name: str) -> None:
    rec = preset_run(name)
    ups = rec.updates()
    assert len(ups) == rec.scenario.steps // 8
    for i in ups:
        before, after = rec.cov[i - 1], rec.cov[i]
        assert is_psd(after)
        d = before - after
        lam = np.linalg.eigvalsh(0.5 * (d + d.T)).min()
        assert lam >= -1e-12 * max(1.0, np.abs(before).max()), (name, int(rec.k[i]), lam)
        assert np.trace(after) < np.trace(before)
        np.testing.assert_array_equal(after, after.T)


@pytest.mark.parametrize("flt", [KF(), EKF()])
def test_inputs_are_not_mutated_and_zero_p0_is_accepted(flt) -> None:
    motion = LinearMotion(np.eye(2), np.full((2, 2), 0.00625), 0.125, np.diag([0.1, 0.15]))
    sensor = LinearSensor(np.array([[1.0, 0.0], [0.0, 2.0]]), np.diag([0.05, 0.075]))
    b0 = Belief.of(np.zeros(2), np.zeros((2, 2)))
    mean0, cov0 = b0.mean.copy(), b0.cov.copy()
    u = np.array([0.1, 0.1])
    u0 = u.copy()
    b1, _ = flt.predict(b0, u, motion)
    np.testing.assert_array_equal(b0.mean, mean0)
    np.testing.assert_array_equal(b0.cov, cov0)
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_allclose(b1.cov, 0.125**2 * np.diag([0.1, 0.15]), rtol=1e-15)
    z = np.array([0.01, 0.03])
    z0 = z.copy()
    m1, c1 = b1.mean.copy(), b1.cov.copy()
    b2, uinfo = flt.update(b1, z, sensor)
    np.testing.assert_array_equal(z, z0)
    np.testing.assert_array_equal(b1.mean, m1)
    np.testing.assert_array_equal(b1.cov, c1)
    assert uinfo.skipped is None
    assert uinfo.nis > 0
    assert not b2.mean.flags.writeable
    # an update from P = 0 leaves P = 0 and the mean where it was (K = 0)
    b3, _ = flt.update(b0, z, sensor)
    np.testing.assert_array_equal(b3.cov, np.zeros((2, 2)))
    np.testing.assert_array_equal(b3.mean, np.zeros(2))


def test_joseph_update_matches_textbook_form_and_stays_symmetric() -> None:
    rng = np.random.default_rng(0)
    sensor = RangeBearing(np.array([10.0, 10.0]), np.diag([0.1, 0.01]))
    for _ in range(50):
        Lm = rng.normal(size=(3, 3))
        P = Lm @ Lm.T
        mu = np.array([rng.uniform(0, 20), rng.uniform(-5, 5), rng.uniform(-3, 3)])
        b = Belief.of(mu, P, (False, False, True))
        z = sensor.h(mu) + rng.normal(size=2) * [0.3, 0.1]
        post, info = EKF().update(b, z, sensor)
        H = sensor.H(mu)
        S = H @ P @ H.T + sensor.noise_cov
        K = P @ H.T @ np.linalg.inv(S)
        np.testing.assert_allclose(info.K, K, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(post.cov, (np.eye(3) - K @ H) @ P, rtol=1e-7, atol=1e-10)
        np.testing.assert_array_equal(post.cov, post.cov.T)
        assert -np.pi <= post.mean[2] < np.pi
        nu = info.innovation
        np.testing.assert_allclose(info.nis, nu @ np.linalg.solve(S, nu), rtol=1e-10)


def test_robot_estimate_on_the_landmark_skips_the_update() -> None:
    # start the robot on the landmark; P_0 = 0 so the estimate is there at the first update
    # only if it does not move: zero wheel rates keep it on M.
    sc = load(
        "q2b",
        [
            "initial.state=[10.0, 10.0, 0.0]",
            "control.u_r=0.0",
            "control.u_l=0.0",
            "steps=40",
        ],
    )
    rec = run_filter(sc, simulate(sc), EKF())
    assert len(rec.skipped) == 5
    assert all("landmark" in s.reason for s in rec.skipped)
    ups = rec.updates()
    assert np.all(np.isnan(rec.nis[ups]))
    assert np.all(np.isfinite(rec.mean)) and np.all(np.isfinite(rec.cov))
    assert np.all(np.isfinite(rec.z[ups]))


def test_singular_innovation_is_skipped_not_crashed() -> None:
    sensor = LinearSensor(np.array([[1.0, 0.0], [0.0, 2.0]]), np.zeros((2, 2)))
    b = Belief.of(np.zeros(2), np.zeros((2, 2)))
    for flt in (KF(), EKF()):
        out, info = flt.update(b, np.array([1.0, 1.0]), sensor)
        assert info.skipped is not None and "positive definite" in info.skipped
        assert out is b


def test_kf_refuses_nonlinear_models_with_a_clear_error() -> None:
    from beliefsim.errors import ModelError

    dd = DiffDrive(0.1, 0.3, 0.125, np.diag([0.1, 0.01]))
    with pytest.raises(ModelError, match="linear motion"):
        KF().predict(Belief.of(np.zeros(3), np.eye(3)), np.zeros(2), dd)


def test_filter_streams_do_not_touch_the_truth() -> None:
    sc = load("q2b", seed=11)
    s1 = make_streams(sc.seed, 1)
    s1.filter.standard_normal(1000)  # a sampling filter drawing from its own stream
    a = simulate(sc, s1)
    b = simulate(sc)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.sensors[0].z, b.sensors[0].z)
    assert rec_events_ok(preset_run("q2b"))


def rec_events_ok(rec) -> bool:
    # an update row follows the predict row of the same k
    ups = rec.updates()
    return bool(
        np.all(rec.event[ups - 1] == PREDICT) and np.all(rec.k[ups - 1] == rec.k[ups])
    ) and bool(np.all(rec.event[ups] == UPDATE))


def test_the_gate_rejects_exactly_the_nis_above_the_chi_square_quantile() -> None:
    """A gate of probability p on an m-component sensor rejects a measurement exactly when
    its NIS exceeds chi2.ppf(p, m), computed here by scipy (m = 2: the range and the
    bearing); some NIS fall between that bound and the m + 1 one, so a gate with the
    wrong degrees of freedom fails this. The engine's bound is the same number."""
    from scipy.stats import chi2

    from beliefsim.engine.batch import gate_bounds
    from beliefsim.record.model import REJECTED
    from beliefsim.sim import run

    sc = load("q2b", ["sensors[0].gate=0.8", "steps=800"], seed=4)
    rec = run(sc)
    bound, wrong = chi2.ppf(0.8, 2), chi2.ppf(0.8, 3)
    rejected = rec.event == REJECTED
    applied = rec.event == UPDATE
    assert rejected.sum() >= 5 and applied.sum() >= 50
    assert (rec.nis[rejected] > bound).all()
    assert (rec.nis[applied] <= bound).all()
    assert ((rec.nis[rejected] > bound) & (rec.nis[rejected] <= wrong)).any()
    # a rejected row keeps the prior: the belief after it is the one before it
    for e in np.flatnonzero(rejected).tolist():
        np.testing.assert_array_equal(rec.mean[e], rec.mean[e - 1])
        np.testing.assert_array_equal(rec.cov[e], rec.cov[e - 1])
    assert gate_bounds(sc) == [pytest.approx(bound, rel=1e-12)]


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_the_smoother_on_a_stack_is_each_runs_own_smoothing(kind: str) -> None:
    """The RTS smoother is written once, on a stack of runs (filters/smoother.rts_stack;
    one run is a stack of one): three q2b runs of different seeds smoothed together give
    each run's own smoothed.csv arrays bit for bit."""
    from beliefsim.filters.smoother import rts_stack
    from beliefsim.sim.runner import run

    recs = [
        run(load("q2b", [f"filter.type={kind}", "filter.smooth=true", "steps=60"], seed=s))
        for s in (1, 2, 3)
    ]
    sc = recs[0].scenario
    ends = recs[0].step_end()
    pred = np.flatnonzero(recs[0].event == PREDICT)
    post = (np.stack([r.mean[ends] for r in recs]), np.stack([r.cov[ends] for r in recs]))
    prior = (np.stack([r.mean[pred] for r in recs]), np.stack([r.cov[pred] for r in recs]))
    ms, Ps = rts_stack(kind, sc.filter_motion(), sc.filter_params, post, prior, recs[0].u[pred])
    for i, r in enumerate(recs):
        assert r.smoothed is not None
        np.testing.assert_array_equal(ms[i], r.smoothed[0])
        np.testing.assert_array_equal(Ps[i], r.smoothed[1])
    assert not np.array_equal(ms[0], ms[1])  # the runs differ: a real stack

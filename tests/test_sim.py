"""Simulation: the realised noises have the SPEC's covariances; streams and schedule."""

from __future__ import annotations

import numpy as np
import pytest

from beliefsim.angles import wrap
from beliefsim.scenarios import load
from beliefsim.sim import make_streams, simulate
from beliefsim.sim.truth import schedule

RUNS = 300


def _check_cov(samples: np.ndarray, want: np.ndarray, z: float = 4.5) -> None:
    """Sample covariance against ``want``, entry by entry, within z standard errors.

    For zero-mean Gaussian samples, the sample second moment of entry (i, j) has
    variance (S_ii S_jj + S_ij^2) / N: the tolerance comes from the sample size.
    """
    N = samples.shape[0]
    got = samples.T @ samples / N
    se = np.sqrt((np.outer(np.diag(want), np.diag(want)) + want**2) / N)
    assert np.all(np.abs(got - want) <= z * se), (got, want, se)
    # the mean is zero within its own standard error
    assert np.all(np.abs(samples.mean(axis=0)) <= z * np.sqrt(np.diag(want) / N))


def test_q1_truth_and_sensor_noise_covariances() -> None:
    w_all, n_all = [], []
    for seed in range(RUNS):
        sc = load("q1", seed=seed)
        sim = simulate(sc)
        B = np.array(sc.motion.B)
        steps = np.diff(sim.states, axis=0) - sim.controls @ B.T
        w_all.append(steps / sc.dt)  # x_k = x_{k-1} + B u + T w  ->  w = (dx - B u) / T
        track = sim.sensors[0]
        C = np.array(sc.sensors[0].C)
        n_all.append(track.z - sim.states[track.steps] @ C.T)
    _check_cov(np.concatenate(w_all), np.diag([0.1, 0.15]))
    _check_cov(np.concatenate(n_all), np.diag([0.05, 0.075]))


def test_q2b_truth_and_sensor_noise_covariances() -> None:
    w_all, n_all = [], []
    for seed in range(RUNS):
        sc = load("q2b", seed=seed)
        sim = simulate(sc)
        X = sim.states
        T = sc.dt
        th = X[:-1, 2]
        # forward speed along the previous heading, and turn rate, minus their nominal values
        v = (np.diff(X[:, 0]) * np.cos(th) + np.diff(X[:, 1]) * np.sin(th)) / T
        om = wrap(np.diff(X[:, 2])) / T
        w_all.append(np.stack([v - 0.5, om - 0.05], axis=1))
        track = sim.sensors[0]
        Xm = X[track.steps]
        d = np.array([10.0, 10.0]) - Xm[:, :2]
        rng = np.hypot(d[:, 0], d[:, 1])
        bearing = np.arctan2(d[:, 1], d[:, 0]) - Xm[:, 2]
        n_all.append(np.stack([track.z[:, 0] - rng, wrap(track.z[:, 1] - bearing)], axis=1))
    _check_cov(np.concatenate(w_all), np.diag([0.1, 0.01]))
    _check_cov(np.concatenate(n_all), np.diag([0.1, 0.01]))


def test_schedule_is_every_eighth_step() -> None:
    assert schedule(800, 8).tolist() == list(range(8, 801, 8))
    assert schedule(1006, 8)[-1] == 1000
    assert schedule(7, 8).size == 0


def test_block_draws_equal_step_by_step_draws() -> None:
    # what lets a live session (drawing one step at a time) reproduce a batch run
    a = make_streams(5, 1).process.standard_normal((50, 2))
    g = make_streams(5, 1).process
    b = np.stack([g.standard_normal(2) for _ in range(50)])
    np.testing.assert_array_equal(a, b)


def test_seed_fixes_the_truth_and_other_seeds_differ() -> None:
    a, b, c = (simulate(load("q2a", seed=s)) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.sensors[0].z, b.sensors[0].z)
    assert not np.array_equal(a.states, c.states)


def test_initial_state_is_drawn_from_the_initial_covariance() -> None:
    sc0 = load("q2a", seed=1)
    assert simulate(sc0).states[0].tolist() == [10.0, 0.0, 0.0]  # P_0 = 0: exact start
    xs = np.stack(
        [
            simulate(
                load("q1", ["initial.cov=[[4.0, 0.0], [0.0, 1.0]]", "steps=1"], seed=s)
            ).states[0]
            for s in range(400)
        ]
    )
    _check_cov(xs, np.diag([4.0, 1.0]))


@pytest.mark.parametrize("name", ["q1", "q2a", "q2b"])
def test_measurement_streams_are_independent_of_the_process_stream(name: str) -> None:
    sc = load(name, seed=9)
    s = make_streams(9, len(sc.sensors))
    s.process.standard_normal(7)  # disturb the process stream only
    sim_a = simulate(sc, s)
    sim_b = simulate(sc)
    np.testing.assert_array_equal(sim_a.sensors[0].noise, sim_b.sensors[0].noise)


def test_a_live_session_runs_the_filter_once_per_step_however_often_it_is_recorded() -> None:
    """drive records the session every frame: the filter must not re-run the steps before
    (it did: 17 ms a frame at k = 1000), and the record still equals `beliefsim run`."""
    from beliefsim.sim.live import LiveSession
    from beliefsim.sim.runner import run

    sc = load("q2b", ["steps=40"], seed=5)
    session = LiveSession(sc)
    calls = []
    real = session.filter.filt.predict
    session.filter.filt.predict = lambda *a: (calls.append(1), real(*a))[1]  # type: ignore[method-assign]
    for _ in range(40):
        session.step(*sc.control)
        session.record()
    assert len(calls) == 40
    rec, ref = session.record(), run(sc)
    np.testing.assert_array_equal(rec.mean, ref.mean)
    np.testing.assert_array_equal(rec.cov, ref.cov)
    np.testing.assert_array_equal(rec.nis, ref.nis)

"""One conformance battery over every registered filter, and the oracles of the UKF,
the particle filter and the RTS smoother."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from beliefsim.filters import registry
from beliefsim.filters.base import Belief
from beliefsim.filters.pf import RECOVERED, systematic_resample
from beliefsim.gaussian import is_psd
from beliefsim.models import DiffDrive, LinearMotion, LinearSensor, RangeBearing
from beliefsim.record.summary import summarize
from beliefsim.scenarios import load
from beliefsim.sim import run, run_filter, simulate

ALL = registry.names()
GAUSSIAN = [f for f in ALL if f != "pf"]
LIN_M = LinearMotion(np.eye(2), np.full((2, 2), 0.00625), 0.125, np.diag([0.1, 0.15]))
LIN_S = LinearSensor(np.array([[1.0, 0.0], [0.0, 2.0]]), np.diag([0.05, 0.075]))
DD = DiffDrive(0.1, 0.3, 0.125, np.diag([0.1, 0.01]))
RB = RangeBearing(np.array([10.0, 10.0]), np.diag([0.1, 0.01]))


def _make(name: str, seed: int = 0):
    return registry.make(name, np.random.default_rng(seed), {"particles": 400})


def _models(name: str):
    return (LIN_M, LIN_S, 2) if registry.is_linear_only(name) else (DD, RB, 3)


@pytest.mark.parametrize("name", ALL)
def test_conformance_no_mutation_symmetric_psd_and_zero_p0(name: str) -> None:
    motion, sensor, n = _models(name)
    f = _make(name)
    angular = motion.angular
    b = Belief.of(np.array([10.0, 0.0, 0.0][:n]), np.zeros((n, n)), angular)  # P_0 = 0
    init = getattr(f, "initialize", None)
    if init is not None:
        b = init(b)
    mean0, cov0 = b.mean.copy(), b.cov.copy()
    u = np.array([5.075, 4.925]) if n == 3 else np.array([0.1, 0.1])
    z = np.array([10.0, 1.5]) if n == 3 else np.array([0.1, 0.2])
    for _ in range(8):
        b2, _ = f.predict(b, u, motion)
        np.testing.assert_array_equal(b.mean, mean0)
        np.testing.assert_array_equal(b.cov, cov0)
        assert not b2.mean.flags.writeable and not b2.cov.flags.writeable
        b, mean0, cov0 = b2, b2.mean.copy(), b2.cov.copy()
        np.testing.assert_array_equal(b.cov, b.cov.T)
        assert is_psd(b.cov)
    post, info = f.update(b, z, sensor)
    np.testing.assert_array_equal(b.mean, mean0)
    np.testing.assert_array_equal(b.cov, cov0)
    assert info.skipped is None and np.isfinite(info.nis)
    np.testing.assert_allclose(post.cov, post.cov.T, rtol=0, atol=1e-15)
    assert is_psd(post.cov)
    if name in GAUSSIAN:  # a measurement never adds uncertainty: P- - P+ is PSD
        d = b.cov - post.cov
        assert np.linalg.eigvalsh(0.5 * (d + d.T)).min() >= -1e-12


@pytest.mark.parametrize("name", [f for f in ALL if not registry.is_linear_only(f)])
def test_conformance_robot_on_the_landmark_is_a_recorded_skip(name: str) -> None:
    sc = load("q2b", ["initial.state=[10.0, 10.0, 0.0]", "control.u_r=0.0", "control.u_l=0.0",
                      "steps=40", f"filter.type={name}"])  # fmt: skip
    if name == "pf":
        sc = load("q2b", ["initial.state=[10.0, 10.0, 0.0]", "control.u_r=0.0", "control.u_l=0.0",
                          "steps=40", "filter.type=pf", "filter.particles=200"])  # fmt: skip
    rec = run(sc)
    s = summarize(rec)
    assert np.isfinite(rec.mean).all() and np.isfinite(rec.cov).all()
    if name == "pf":
        # the PF never linearises: particles on the landmark are weighted, nothing skipped
        assert s["updates_applied"] == 5 and np.isfinite(rec.nis[rec.updates()]).all()
    else:
        assert s["updates_skipped"] == 5 and "landmark" in s["skipped_updates"][0]["reason"]


@pytest.mark.parametrize("name", ALL)
def test_conformance_same_seed_same_bytes(name: str, tmp_path: Path) -> None:
    from beliefsim.record.writer import steps_csv

    preset = "q1" if registry.is_linear_only(name) else "q2a"
    ov = ["steps=64", f"filter.type={name}"] + (["filter.particles=300"] if name == "pf" else [])
    a = steps_csv(run(load(preset, ov, seed=4)))
    assert a == steps_csv(run(load(preset, ov, seed=4)))
    assert a != steps_csv(run(load(preset, ov, seed=5)))


def test_ukf_on_q1_equals_the_kf() -> None:
    kf = run(load("q1", seed=2))
    ukf = run(load("q1", ["filter.type=ukf"], seed=2))
    np.testing.assert_allclose(ukf.mean, kf.mean, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ukf.cov, kf.cov, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ukf.nis, kf.nis, rtol=1e-9, equal_nan=True)


def test_pf_approaches_the_kf_on_q1_within_its_monte_carlo_error() -> None:
    # R independent filter streams over one truth: the spread of the PF's posterior mean
    # across them is its Monte Carlo error, measured; the average over R must sit within
    # 4 standard errors of the KF (the exact posterior), and the spread must shrink like
    # 1 / N when the particles grow tenfold (ratio between 3 and 30).
    sc = load("q1", ["steps=64"], seed=3)
    sim = simulate(sc)
    kf = run_filter(sc, sim, registry.make("kf", np.random.default_rng(0)))
    last = kf.step_end()[-1]
    R = 16
    spread = {}
    for N in (200, 2000):
        pf_sc = load("q1", ["steps=64", "filter.type=pf", f"filter.particles={N}"], seed=3)
        means = np.array([
            run_filter(pf_sc, sim, registry.make("pf", np.random.default_rng(100 + r),
                                                 pf_sc.filter_params)).mean[last]
            for r in range(R)
        ])  # fmt: skip
        se = means.std(axis=0, ddof=1) / np.sqrt(R)
        assert np.all(np.abs(means.mean(axis=0) - kf.mean[last]) <= 4 * se + 1e-12), (N, se)
        spread[N] = float(np.sum(means.var(axis=0, ddof=1)))
    assert 3.0 < spread[200] / spread[2000] < 30.0, spread


def test_pf_recovers_when_every_weight_underflows() -> None:
    pf = _make("pf")
    tiny = LinearSensor(np.array([[1.0, 0.0], [0.0, 2.0]]), np.diag([1e-300, 1e-300]))
    b = pf.initialize(Belief.of(np.zeros(2), 0.01 * np.eye(2)))
    post, info = pf.update(b, np.array([1e10, -1e10]), tiny)  # d^T R^-1 d overflows: all -inf
    assert info.note == RECOVERED and info.skipped is None
    assert np.isfinite(post.mean).all() and np.isfinite(post.cov).all()
    assert np.isfinite(post.log_weights).all()
    tiny_r = "filter.measurement_noise_cov=[[[1e-320, 0.0], [0.0, 1e-320]]]"  # r^2 overflows
    rec = run(load("q1", ["steps=16", "filter.type=pf", "filter.particles=100", tiny_r]))
    s = summarize(rec)
    assert s["filter_notes"] and s["filter_notes"][0]["note"] == RECOVERED
    assert np.isfinite(rec.mean).all()


def test_systematic_resampling_keeps_the_proportions() -> None:
    w = np.array([0.5, 0.25, 0.125, 0.125])
    idx = systematic_resample(np.repeat(w, 250) / 250, 0.37)
    counts = np.bincount(idx // 250, minlength=4)
    np.testing.assert_array_equal(counts, [500, 250, 125, 125])


def _batch_least_squares(sc, rec) -> np.ndarray:
    """The MAP trajectory of q1 given all measurements: one linear solve (x_0 known).
    q1's model from the SPEC, with this test's own constants (none of the project's
    objects): x_k = x_(k-1) + B u + T w, B = (rT/2) [[1, 1], [1, 1]], u = (0.1, 0.1),
    Q = T^2 diag(0.1, 0.15); z = C x + n, C = [[1, 0], [0, 2]], R = diag(0.05, 0.075)."""
    T, r = 1.0 / 8.0, 0.1
    K = sc.steps
    Qi = np.linalg.inv(T**2 * np.diag([0.1, 0.15]))
    Ri = np.linalg.inv(np.diag([0.05, 0.075]))
    C = np.array([[1.0, 0.0], [0.0, 2.0]])
    Bu = (r * T / 2) * np.array([[1.0, 1.0], [1.0, 1.0]]) @ np.array([0.1, 0.1])
    n = 2
    A = np.zeros((n * K, n * K))  # unknowns x_1..x_K
    b = np.zeros(n * K)
    x0 = np.zeros(2)
    for k in range(1, K + 1):
        i = slice(n * (k - 1), n * k)
        # (x_k - x_{k-1} - Bu)^T Qi (...)
        A[i, i] += Qi
        if k == 1:
            b[i] += Qi @ (x0 + Bu)
        else:
            j = slice(n * (k - 2), n * (k - 1))
            A[j, j] += Qi
            A[i, j] -= Qi
            A[j, i] -= Qi
            b[i] += Qi @ Bu
            b[j] -= Qi @ Bu
    ups = rec.updates()
    for e in ups.tolist():
        k = int(rec.k[e])
        i = slice(n * (k - 1), n * k)
        A[i, i] += C.T @ Ri @ C
        b[i] += C.T @ Ri @ rec.z[e]
    return np.linalg.solve(A, b).reshape(K, n)


def test_rts_on_q1_is_the_batch_least_squares_solution() -> None:
    sc = load("q1", ["steps=160", "filter.smooth=true"], seed=6)
    rec = run(sc)
    assert rec.smoothed is not None
    ms, _ = rec.smoothed
    np.testing.assert_allclose(ms[1:], _batch_least_squares(sc, rec), rtol=0, atol=1e-9)


@pytest.mark.parametrize(("name", "flt"), [("q1", "kf"), ("q2a", "ekf"), ("q2a", "ukf")])
def test_the_smoother_beats_the_filter_over_many_runs(name: str, flt: str) -> None:
    # paired over 60 seeded runs: the smoother's position RMSE is lower, by more than
    # 4 standard errors of the paired difference
    d = []
    for seed in range(60):
        s = summarize(run(load(name, ["steps=240", f"filter.type={flt}", "filter.smooth=true"],
                               seed=seed)))  # fmt: skip
        d.append(s["rmse_position_m"] - s["smoother"]["rmse_position_m"])
    d = np.array(d)
    assert d.mean() > 4 * d.std(ddof=1) / np.sqrt(len(d)), (d.mean(), d.std())


def test_smoothed_csv_round_trips(tmp_path: Path, cli) -> None:
    from beliefsim.record.reader import load_run

    r = cli("run", "q2a", "--smooth", "--set", "steps=80", "--out", str(tmp_path / "s"))
    assert r.code == 0, r.err
    rec = load_run(tmp_path / "s")
    assert rec.smoothed is not None and rec.smoothed[0].shape == (81, 3)
    r = cli("run", "q2b", "--filter", "pf", "--smooth", "--out", str(tmp_path / "bad"))
    assert r.code == 2 and "filter.smooth" in r.err and not (tmp_path / "bad").exists()


def test_compare_runs_every_filter_on_one_truth(cli, tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    r = cli("compare", "q2b", "--filters", "ekf,ukf,pf", "--seed", "3", "--set", "steps=120",
            "--set", "filter.particles=300", "--out", str(out))  # fmt: skip
    assert r.code == 0, r.err
    table = json.loads((out / "compare.json").read_text())
    assert [row["filter"] for row in table["filters"]] == ["ekf", "ukf", "pf"]
    truths = []
    for f in ("ekf", "ukf", "pf"):
        lines = (out / f / "steps.csv").read_text().splitlines()
        head = lines[0].split(",")
        cols = [i for i, h in enumerate(head) if h.startswith("true_")]
        truths.append([[ln.split(",")[i] for i in cols] for ln in lines[1:]])
    assert truths[0] == truths[1] == truths[2]  # one truth, identical bytes
    assert (out / "pf" / "particles.npz").is_file()
    assert (out / "figures" / "trajectory.png").is_file()
    r = cli("compare", "q2b", "--filters", "ekf,magic", "--out", str(tmp_path / "x"))
    assert r.code == 2 and "--filters" in r.err and not (tmp_path / "x").exists()


def _new_models():  # type: ignore[no-untyped-def]
    from beliefsim.models import BearingOnly, RangeOnly
    from beliefsim.models.odometry import Augmented, Odometry

    odo = Augmented(Odometry(0.1, np.eye(2), 0.05, 0.05, 0.01, (1e-3, 1e-3)), ("bias_0",), (1e-3,))
    return {
        "odometry+range with a bias state": (
            odo, RangeOnly(np.array([5.0, 5.0]), np.eye(1) * 0.25, bias_state=3),
            np.array([0.0, 0.0, 0.0, 1.0]), np.diag([0.01, 0.01, 0.01, 1.0]),
            np.array([0.05, 0.01]), np.array([8.0]),
        ),
        "diff drive+bearing": (
            DD, BearingOnly(np.array([10.0, 10.0]), np.eye(1) * 0.01),
            np.array([10.0, 0.0, 0.0]), np.diag([0.01, 0.01, 0.01]),
            np.array([5.075, 4.925]), np.array([1.5]),
        ),
    }  # fmt: skip


@pytest.mark.parametrize("case", sorted(_new_models()))
@pytest.mark.parametrize("name", [f for f in ALL if not registry.is_linear_only(f)])
def test_conformance_covers_the_new_models(name: str, case: str) -> None:
    motion, sensor, m0, P0, u, z = _new_models()[case]
    f = _make(name)
    b = Belief.of(m0, P0, motion.angular)
    init = getattr(f, "initialize", None)
    if init is not None:
        b = init(b)
    for _ in range(5):
        mean0, cov0 = b.mean.copy(), b.cov.copy()
        b2, _ = f.predict(b, u, motion)
        np.testing.assert_array_equal(b.mean, mean0)  # no mutation
        np.testing.assert_array_equal(b.cov, cov0)
        b = b2
        np.testing.assert_allclose(b.cov, b.cov.T, atol=1e-15)
        assert is_psd(b.cov)
    post, info = f.update(b, z, sensor)
    assert info.skipped is None and np.isfinite(info.nis)
    assert is_psd(post.cov) and np.trace(post.cov) <= np.trace(b.cov) + 1e-12
    if name == "ukf":  # the UKF's prior agrees with the EKF's where the model is near linear
        e, _ = _make("ekf").predict(Belief.of(m0, P0 * 1e-6, motion.angular), u, motion)
        k, _ = f.predict(Belief.of(m0, P0 * 1e-6, motion.angular), u, motion)
        # the process noise enters f nonlinearly (through the heading): its second-order
        # effect on the mean is d s_t^2 / 8 = 9.4e-9 m here (the 9.6e-9 seen), which the EKF drops
        np.testing.assert_allclose(k.mean, e.mean, atol=5e-8)
        np.testing.assert_allclose(k.cov, e.cov, rtol=1e-4, atol=1e-12)

"""SLAM (SPEC, "Build the map"): the scenario's keys and their errors, the record and
its map files read back, a data run that builds the map from its labels, and
consistency where the EKF is nearly linear. EKF-SLAM's overconfidence against
first-estimates Jacobians is held in tests/test_readme.py (the README states it).

The independent EKF-SLAM oracle (its own growing-state filter, equal to the record to
1e-9) is tests/test_slam_oracle.py.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from beliefsim.record.model import NEW_LANDMARK, UPDATE
from beliefsim.record.reader import load_run
from beliefsim.scenarios import from_dict, load, read_preset
from beliefsim.sim.runner import run
from conftest import assert_refused

FEJ = 'filter.jacobians="first_estimates"'


def _slam_raw(**sensor: object) -> dict[str, object]:
    raw = read_preset("slam")
    raw["sensors"][0] |= sensor  # type: ignore[index]
    return raw


@pytest.mark.parametrize(
    ("change", "field", "says"),
    [
        ({"sensors": [{"type": "bearing", "every": 8, "landmarks": [[1.0, 2.0]],
                       "noise_cov": [[0.1]], "estimate_landmarks": True}],
          "filter": {"type": "ukf"}}, "filter.type", "expected ekf with a bearing sensor"),
        ({"filter": {"type": "pf", "jacobians": "first_estimates"}}, "filter.jacobians",
         "expected standard with filter.type = \"pf\""),
        ({"filter": {"type": "ukf", "jacobians": "first_estimates"}}, "filter.jacobians",
         "expected standard with filter.type = \"ukf\""),
        ({"filter": {"type": "ekf", "jacobians": "fej"}}, "filter.jacobians",
         "standard, first_estimates"),
    ],
)  # fmt: skip
def test_bad_slam_settings_name_the_field(change: dict, field: str, says: str, cli, tmp_path):
    raw = read_preset("slam") | change
    path = tmp_path / "bad.toml"
    path.write_text(_toml(raw))
    res = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert_refused(res, field, says, tmp_path / "out")


def _toml(raw: dict) -> str:
    from beliefsim.scenarios import toml_out

    return toml_out.dumps(raw)


def test_jacobians_need_a_sensor_that_builds_the_map(cli, tmp_path):
    res = cli("run", "q2b", "--set", FEJ, "--out", str(tmp_path / "o"))
    assert res.code == 2
    assert "filter.jacobians" in res.err and "estimate_landmarks" in res.err


def test_first_estimates_need_a_pose_model(cli, tmp_path):
    raw = read_preset("slam")
    raw["filter"]["jacobians"] = "first_estimates"  # type: ignore[index]
    raw["sensors"][0]["estimate_landmarks"] = True  # type: ignore[index]
    sc = from_dict(raw)
    assert sc.filter.jacobians == "first_estimates"
    doc = sc.to_dict()
    assert doc["sensors"][0]["estimate_landmarks"] is True
    assert doc["filter"]["jacobians"] == "first_estimates"
    assert from_dict(doc) == sc  # the resolved scenario reads back to itself


def test_the_record_has_the_map_and_reads_back_to_its_bytes(cli, tmp_path):
    out = tmp_path / "slam"
    assert cli("run", "slam", "--set", "steps=300", "--seed", "4", "--out", str(out)).code == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["map.csv", "map_trace.csv", "scenario.toml", "steps.csv", "summary.json"]
    rows = list(csv.DictReader(io.StringIO((out / "steps.csv").read_text())))
    head = list(rows[0])
    assert head[3:6] == ["sensor", "landmark", "true_landmark"] and head[-1] == "nees_map"
    placed = [r for r in rows if r["event"] == "new_landmark"]
    assert placed and all(r["nu_range"] == "" and r["nis"] == "" for r in placed)
    # known correspondences: the filter's id is the truth's
    assert all(r["landmark"] == r["true_landmark"] for r in rows if r["event"] != "predict"
               and r["event"] != "init")  # fmt: skip
    table = list(csv.DictReader(io.StringIO((out / "map.csv").read_text())))
    assert [int(r["landmark"]) for r in table] == sorted(int(r["landmark"]) for r in placed)
    # a rerun from the record gives the same bytes, the map files included
    again = tmp_path / "again"
    assert cli("run", str(out), "--out", str(again)).code == 0
    for name in names:
        assert (again / name).read_bytes() == (out / name).read_bytes(), name
    rec = load_run(out)
    from beliefsim.record.maps import map_csv, map_trace_csv

    assert map_csv(rec) == (out / "map.csv").read_text()
    assert map_trace_csv(rec) == (out / "map_trace.csv").read_text()


def test_summary_scores_the_map_against_the_truth():
    rec = run(load("slam", ["steps=400"], seed=2))
    from beliefsim.record.summary import summarize

    s = summarize(rec)
    mp = rec.slam
    assert mp is not None and mp.truth is not None
    placed = mp.placed
    assert s["landmarks_estimated"] == int(placed.sum()) > 3
    err = np.hypot(*(mp.mean[placed] - mp.truth[placed]).T)
    assert s["map_rmse_m"] == pytest.approx(math.sqrt(np.mean(err**2)), rel=1e-12)
    # each landmark placed on its new_landmark row, updated on its update rows
    for j in np.flatnonzero(placed):
        assert rec.event[mp.created[j]] == NEW_LANDMARK and rec.landmark[mp.created[j]] == j
        assert mp.updates[j] == np.sum((rec.event == UPDATE) & (rec.landmark == j))
    assert s["updates"] == int(np.sum(rec.event == UPDATE))


def _end_nees(overrides: list[str], seeds: range) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per seed: the whole state's NEES at the end, its dof, and the robot's NEES."""
    whole, dof, robot = [], [], []
    base = load("slam", overrides)
    for s in seeds:
        rec = run(base.with_seed(s))
        assert rec.slam is not None
        whole.append(rec.slam.nees_map[-1])
        dof.append(3 + 2 * int(rec.slam.placed.sum()))
        robot.append(rec.nees[-1])
    return np.array(whole), np.array(dof), np.array(robot)


@pytest.mark.parametrize("filt", ["ekf", "ukf"])
def test_nearly_linear_slam_is_consistent(filt: str):
    """With noise 100x smaller the linearisation errors vanish: the sum over 30 runs of
    the whole state's NEES at the end is chi-square with the sum of their dofs (every
    placed landmark's cross-covariances must be right for that), for EKF-SLAM and
    UKF-SLAM (whose cross-covariances come from the regression, decision 0026)."""
    small = [
        "sensors[0].noise_cov=[[0.0001,0.0],[0.0,0.000003]]",
        "motion.noise_cov=[[0.001,0.0],[0.0,0.0001]]",
        "steps=400",
        f"filter.type={filt}",
    ]
    whole, dof, robot = _end_nees(small, range(30))
    lo, hi = chi2.ppf([0.0005, 0.9995], dof.sum())
    assert lo < whole.sum() < hi, (whole.sum(), dof.sum())
    lo3, hi3 = chi2.ppf([0.0005, 0.9995], 3 * len(robot))
    assert lo3 < robot.sum() < hi3


def test_a_data_run_builds_the_map_from_labelled_sightings(tmp_path, cli):
    """A simulated record's inputs and sightings written as data files: the data run
    (no `every`, landmarks from the data's labels) gives the simulated run's estimate."""
    sim = run(load("slam", ["steps=240"], seed=1))
    pred = np.flatnonzero(sim.event == 1)
    ctrl = ["t,u_r,u_l"] + [
        f"{float(sim.t[e])!r},{float(sim.u[e, 0])!r},{float(sim.u[e, 1])!r}" for e in pred.tolist()
    ]
    ms = ["t,sensor,landmark,range,bearing"]
    for e in np.flatnonzero(sim.event >= UPDATE).tolist():
        ms.append(
            f"{float(sim.t[e])!r},0,{sim.landmark[e]},{float(sim.z[e, 0])!r},{float(sim.z[e, 1])!r}"
        )
    (tmp_path / "controls.csv").write_text("\n".join(ctrl) + "\n")
    (tmp_path / "measurements.csv").write_text("\n".join(ms) + "\n")
    raw = read_preset("slam")
    del raw["steps"]
    del raw["sensors"][0]["every"]  # type: ignore[index]
    raw["sensors"][0].pop("landmarks")  # type: ignore[union-attr]
    raw["sensors"][0].pop("max_range")  # type: ignore[union-attr]
    raw["data"] = {"controls": "controls.csv", "measurements": "measurements.csv"}
    (tmp_path / "run.toml").write_text(_toml(raw))
    res = cli("run", str(tmp_path / "run.toml"), "--out", str(tmp_path / "out"))
    assert res.code == 0, res.err
    rec = load_run(tmp_path / "out")
    assert rec.slam is not None and rec.slam.truth is None
    np.testing.assert_allclose(rec.mean, sim.mean, rtol=1e-12, atol=1e-12)
    placed = rec.slam.placed
    np.testing.assert_allclose(rec.slam.mean[placed], sim.slam.mean[placed], rtol=1e-12)
    assert np.isnan(rec.slam.nees_map).all()
    assert Path(tmp_path / "out" / "map.csv").read_text().count("\n") == placed.sum() + 1


def test_a_large_map_keeps_its_whole_states_within_a_budget(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """nees_map needs each row's whole state; past the budget every other kept row goes
    (a map of hundreds of landmarks kept gigabytes): the rows kept give the same NEES."""
    from beliefsim.sim import map_nees

    sc = load("slam", ["steps=300"])
    full = run(sc).slam
    monkeypatch.setattr(map_nees, "BUDGET", 200_000)
    thin = run(sc).slam
    assert full is not None and thin is not None
    kept = np.isfinite(thin.nees_map)
    assert 0 < kept.sum() < np.isfinite(full.nees_map).sum()
    np.testing.assert_array_equal(thin.nees_map[kept], full.nees_map[kept])
    assert np.isnan(thin.nees_map[~kept]).all()


def test_ukf_slam_steps_equal_the_ekfs_where_the_model_is_linear():
    """The UKF's regression is its statistical linearisation: for a linear motion its
    predict carries the map's cross-covariance by F exactly as the EKF does, and a
    linear sensor of the robot updates as the Kalman filter (P - K S K^T against the
    Joseph form); the blocks' sigma points see nothing of the padded slots."""
    from beliefsim.filters import slam, slam_ukf
    from beliefsim.filters.ukf import UKF
    from beliefsim.models import LinearMotion, LinearSensor

    rng = np.random.default_rng(5)
    lay = slam.MapLayout(3, 4, (False, False, False))
    A = rng.normal(size=(3, 3)) * 0.3 + np.eye(3)
    motion = LinearMotion(A=A, B=rng.normal(size=(3, 2)), dt=0.1,
                          noise_cov=np.diag([0.3, 0.2, 0.1]), state_names=("x", "y", "c"),
                          angular=(False,) * 3)  # fmt: skip
    G = rng.normal(size=(2, lay.n, lay.n))
    cov = np.matmul(G, G.swapaxes(1, 2)) * 0.05
    cov[:, lay.at(2), :] = cov[:, :, lay.at(2)] = 0.0  # a slot not placed
    mean = rng.normal(size=(2, lay.n))
    mean[:, lay.at(2)] = 0.0
    u = np.array([0.4, -0.2])
    ukf = UKF(alpha=0.7, beta=2.0, kappa=1.0)
    m_u, P_u = slam_ukf.predict_stack(lay, mean, cov, u, motion, ukf)
    m_e, P_e = slam.predict_stack(lay, mean, cov, u, motion)
    np.testing.assert_allclose(m_u, m_e, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P_u, P_e, rtol=0, atol=1e-12)
    assert not P_u[:, lay.at(2), :].any() and not P_u[:, :, lay.at(2)].any()
    sensor = LinearSensor(
        C=np.array([[1.0, 0.0, 0.5], [0.0, 2.0, 0.0]]), noise_cov=np.diag([0.2, 0.1])
    )
    z = rng.normal(size=(2, 2))
    cols = np.arange(3)
    got = slam_ukf.update_block(lay, m_e, P_e, cols, sensor.h, sensor.residual,
                                sensor.noise_cov, z, ukf)  # fmt: skip
    Hs = np.broadcast_to(sensor.C, (2, 2, 3))
    z_hat = m_e[:, :3] @ sensor.C.T
    want = slam.kalman_update_cols(lay, m_e, P_e, z - z_hat, z_hat, Hs, cols, sensor.noise_cov)
    for name in ("mean", "cov", "S", "nis"):
        np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-10,
                                   atol=1e-12, err_msg=name)  # fmt: skip


def test_fastslam_with_a_known_pose_is_ekf_slam_exactly():
    """With the filter's process noise zero and the start known, every particle is the
    same path: FastSLAM's landmark EKFs are then EKF-SLAM's landmarks (its robot block
    stays zero, so its gain moves the map alone), equal to rounding, and so are the
    innovation and the NIS of every update."""
    over = ["filter.process_noise_cov=[[0.0,0.0],[0.0,0.0]]", "steps=240"]
    e = run(load("slam", [*over, "filter.type=ekf"], seed=2))
    p = run(load("slam", [*over, "filter.type=pf", "filter.particles=50"], seed=2))
    assert e.slam is not None and p.slam is not None
    np.testing.assert_allclose(p.mean, e.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.slam.trace_mean, e.slam.trace_mean, rtol=1e-12, atol=1e-12,
                               equal_nan=True)  # fmt: skip
    np.testing.assert_allclose(p.slam.trace_cov, e.slam.trace_cov, rtol=1e-10, atol=1e-15,
                               equal_nan=True)  # fmt: skip
    up = e.updates()
    np.testing.assert_allclose(p.nis[up], e.nis[up], rtol=1e-9, equal_nan=True)
    assert np.array_equal(p.event, e.event) and int(e.slam.placed.sum()) >= 4


def test_range_only_fastslam_with_a_known_pose_is_ekf_slam():
    """The same with a range-only sensor (seen to 30 m: every landmark placed by the
    delayed fix of decision 0020, then updated): each particle's landmark is EKF-SLAM's
    to 1e-8. Not to rounding: the fix is scipy's least squares, which stops within its
    own tolerance, and the two paths hand it positions that differ by rounding (measured
    4.3e-9 m at most, the NIS 3.6e-7 relative)."""
    over = ["filter.process_noise_cov=[[0.0,0.0],[0.0,0.0]]", "steps=800",
            'sensors[0].type="range"', "sensors[0].noise_cov=[[0.01]]",
            "sensors[0].max_range=30.0"]  # fmt: skip
    e = run(load("slam", [*over, "filter.type=ekf"], seed=2))
    p = run(load("slam", [*over, "filter.type=pf", "filter.particles=50"], seed=2))
    assert e.slam is not None and p.slam is not None
    assert int(e.slam.placed.sum()) == int(p.slam.placed.sum()) == 12
    np.testing.assert_allclose(p.mean, e.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.slam.trace_mean, e.slam.trace_mean, rtol=0, atol=1e-8,
                               equal_nan=True)  # fmt: skip
    np.testing.assert_allclose(p.slam.trace_cov, e.slam.trace_cov, rtol=1e-8, atol=1e-12,
                               equal_nan=True)  # fmt: skip
    up = np.flatnonzero(e.event == UPDATE)
    assert len(up) > 100
    np.testing.assert_allclose(p.nis[up], e.nis[up], rtol=1e-6)
    assert np.array_equal(p.event, e.event)


def test_fastslam_with_many_particles_agrees_with_ekf_slam_on_a_nearly_linear_case():
    """Noise 100x smaller (nearly linear), 120 steps: FastSLAM's 4,000 particles end
    where EKF-SLAM ends, to within half a standard deviation of the robot and of every
    landmark, with covariances within [0.6, 1.6] of the EKF's (measured at seed 0:
    0.15 sd and 0.8-1.1 with 2,000 to 8,000 particles; 500 particles give 0.2-0.8: the
    particles' spread shrinks as resampling loses them, FastSLAM's known weakness)."""
    small = [
        "sensors[0].noise_cov=[[0.0001,0.0],[0.0,0.000003]]",
        "motion.noise_cov=[[0.001,0.0],[0.0,0.0001]]",
        "steps=120",
    ]
    e = run(load("slam", [*small, "filter.type=ekf"], seed=0))
    p = run(load("slam", [*small, "filter.type=pf", "filter.particles=4000"], seed=0))
    assert e.slam is not None and p.slam is not None
    sd = np.sqrt(np.diag(e.cov[-1]))
    assert (np.abs(p.mean[-1] - e.mean[-1]) < 0.5 * sd).all()
    assert (np.diag(p.cov[-1]) / np.diag(e.cov[-1]) > 0.6).all()
    assert (np.diag(p.cov[-1]) / np.diag(e.cov[-1]) < 1.6).all()
    ok = e.slam.placed & p.slam.placed
    assert ok.sum() >= 4 and np.array_equal(e.slam.placed, p.slam.placed)
    for j in np.flatnonzero(ok).tolist():
        s = np.sqrt(np.diag(e.slam.cov[j]))
        assert (np.abs(p.slam.mean[j] - e.slam.mean[j]) < 0.5 * s).all(), j
        ratio = np.diag(p.slam.cov[j]) / np.diag(e.slam.cov[j])
        assert ((ratio > 0.6) & (ratio < 1.6)).all(), (j, ratio)


def test_fastslam_places_a_range_fix_on_each_particles_pose_as_ekf_slam_on_its_estimate():
    """A range-only fix placed in 20,000 particles spread about a pose (sd 0.1 m, 0.02
    rad): the mixture's landmark covariance and its cross-covariance with the robot are
    EKF-SLAM's for the same fix on the mixture's mean and covariance (slam.place_fix:
    A P_rr A^T + P_LS, A P_r,*), to within the heading's curvature (1%)."""
    from beliefsim.filters import fastslam, slam

    rng = np.random.default_rng(4)
    lay = slam.MapLayout(3, 1, (False, False, True))
    P_rr = np.diag([0.01, 0.02, 0.0004])
    X = rng.multivariate_normal([2.0, 1.0, 0.3], P_rr, size=20_000)[None]
    P = X.shape[1]
    parts = fastslam.Particles(X, np.full((1, P), -math.log(P)), np.zeros((1, P, 1, 2)),
                               np.zeros((1, P, 1, 2, 2)))  # fmt: skip
    mean, cov = fastslam.summary(parts, lay, np.array([[False]]))
    fix = slam.RangeFix(np.array([7.0, 4.0]), np.array([[0.05, 0.01], [0.01, 0.03]]),
                        np.zeros(2), np.zeros(2))  # fmt: skip
    placed = fastslam.place_fix(parts, 0, fix, mean[:, :3], None, None)
    got_mean, got = fastslam.summary(placed, lay, np.array([[True]]))
    ref_mean, ref = slam.place_fix(lay, mean, cov, 0, fix, None, None)
    np.testing.assert_allclose(got_mean[0], ref_mean[0], rtol=0, atol=2e-3)
    scale = np.sqrt(np.outer(np.diag(ref[0]), np.diag(ref[0])))
    np.testing.assert_array_less(np.abs(got[0] - ref[0]), 0.01 * scale + 1e-12)

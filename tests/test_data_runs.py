"""Recorded data (SPEC, "Recorded data"), the odometry model, biases, gates, and Plaza2.

Oracles: the simulated run a data run was written from; an EKF written here for the
odometry and range-with-bias model; the committed conversion of the Plaza2 .mat.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from beliefsim.record.model import REJECTED
from beliefsim.record.summary import summarize
from beliefsim.scenarios import load, read_preset, toml_out
from beliefsim.sim.runner import run
from beliefsim.sim.truth import simulate

ROOT = Path(__file__).resolve().parents[1]
PLAZA = ROOT / "examples" / "plaza2"


def write_q2b_as_data(tmp: Path, seed: int = 3) -> Path:
    """q2b's own simulated controls, measurements and truth as a data run."""
    sc = load("q2b", seed=seed)
    sim = simulate(sc)
    K = sc.steps
    t = (np.arange(1, K + 1) * sc.dt).tolist()
    lines = ["t,u_r,u_l"] + [
        f"{ti!r},{u[0]!r},{u[1]!r}" for ti, u in zip(t, sim.controls.tolist(), strict=False)
    ]
    (tmp / "controls.csv").write_text("\n".join(lines) + "\n")
    track = sim.sensors[0]
    lines = ["t,sensor,landmark,range,bearing"] + [
        f"{k * sc.dt!r},0,0,{z[0]!r},{z[1]!r}"
        for k, z in zip(track.steps.tolist(), track.z.tolist(), strict=False)
    ]
    (tmp / "measurements.csv").write_text("\n".join(lines) + "\n")
    st = sim.states
    lines = ["t,x,y,theta"] + [
        f"{k * sc.dt!r},{x!r},{y!r},{h!r}" for k, (x, y, h) in enumerate(st.tolist())
    ]
    (tmp / "truth.csv").write_text("\n".join(lines) + "\n")
    raw = read_preset("q2b")
    del raw["steps"]
    raw["sensors"][0].pop("every")
    raw["seed"] = seed
    raw["data"] = {
        "controls": "controls.csv",
        "measurements": "measurements.csv",
        "truth": "truth.csv",
    }
    # the filter starts where the simulated run's filter started
    (tmp / "scenario.toml").write_text(toml_out.dumps(raw))
    return tmp / "scenario.toml"


def test_a_data_run_of_q2bs_own_measurements_equals_the_simulated_run(tmp_path: Path) -> None:
    path = write_q2b_as_data(tmp_path)
    data_rec = run(load(str(path)))
    sim_rec = run(load("q2b", seed=3))
    for name in ("k", "event", "u", "mean", "cov", "z", "nu", "nis"):
        np.testing.assert_allclose(
            getattr(data_rec, name), getattr(sim_rec, name), rtol=0, atol=1e-12, err_msg=name
        )
    # the truth is interpolated at the rows' times: at the steps it is the truth itself
    np.testing.assert_allclose(data_rec.truth, sim_rec.truth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(data_rec.nees, sim_rec.nees, rtol=1e-6)


def test_a_data_record_reruns_from_its_own_folder_byte_for_byte(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    path = write_q2b_as_data(tmp_path)
    assert cli("run", str(path), "--out", str(tmp_path / "a")).code == 0
    assert cli("run", str(tmp_path / "a"), "--out", str(tmp_path / "b")).code == 0
    for name in ("steps.csv", "summary.json", "scenario.toml", "controls.csv", "truth.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


@pytest.mark.parametrize(
    ("file", "line", "text", "message"),
    [
        ("controls.csv", 5, "0.1,5.0,5.0", "line 5, column 1 (t): expected a time after"),
        (
            "measurements.csv",
            3,
            "2.0,7,0,10.0,0.1",
            "line 3, column 2 (sensor): expected a sensor index below 1",
        ),
        (
            "measurements.csv",
            3,
            "2.0,0,4,10.0,0.1",
            "line 3, column 3 (landmark): expected a landmark index below 1",
        ),
        (
            "controls.csv",
            4,
            "0.375,abc,5.0",
            "line 4, column 2 (u_r): expected a number, got 'abc'",
        ),
        ("truth.csv", 1, "t,x,y", "line 1: missing column 'theta'"),
    ],
)
def test_bad_data_files_name_file_line_and_column(
    tmp_path: Path,
    cli,
    file: str,
    line: int,
    text: str,
    message: str,  # type: ignore[no-untyped-def]
) -> None:
    path = write_q2b_as_data(tmp_path)
    lines = (tmp_path / file).read_text().splitlines()
    lines[line - 1] = text
    (tmp_path / file).write_text("\n".join(lines) + "\n")
    r = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert r.code == 2, r.err
    assert len(r.err.strip().splitlines()) == 1
    assert file in r.err and message in r.err, r.err
    assert not (tmp_path / "out").exists()


def test_files_as_spreadsheets_save_them_give_the_same_record(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """A byte-order mark, CRLF line ends, blank lines, comments (one with an unbalanced
    quote, which CSV parsing would run into the next lines) and a trailing blank line (as
    a spreadsheet or an editor on Windows saves a CSV) give the same steps.csv and
    summary.json; the record carries each file as it was read."""
    (tmp_path / "plain").mkdir()
    path = write_q2b_as_data(tmp_path / "plain")
    assert cli("run", str(path), "--out", str(tmp_path / "a")).code == 0
    for name in ("controls.csv", "measurements.csv", "truth.csv"):
        f = tmp_path / "plain" / name
        lines = f.read_text().splitlines()
        lines = [lines[0], "", '# units: s,"rad/s', *lines[1:4], "  ,  ", *lines[4:], ""]
        f.write_bytes(b"\xef\xbb\xbf" + "\r\n".join(lines).encode() + b"\r\n\r\n")
    r = cli("run", str(path), "--out", str(tmp_path / "b"))
    assert r.code == 0, r.err
    for name in ("steps.csv", "summary.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert (tmp_path / "b" / "truth.csv").read_bytes() == (
        tmp_path / "plain" / "truth.csv"
    ).read_bytes()
    # and a bad cell after the blank and comment lines is named by its own line
    f = tmp_path / "plain" / "controls.csv"
    lines = f.read_bytes().decode("utf-8-sig").split("\r\n")
    assert lines[5].count(",") == 2  # the third data row, on line 6 of the file
    lines[5] = "0.375,abc,5.0"
    f.write_bytes("\r\n".join(lines).encode())
    r = cli("run", str(path), "--out", str(tmp_path / "c"))
    assert r.code == 2 and "controls.csv: line 6, column 2 (u_r): expected a number" in r.err, r.err


@pytest.mark.parametrize(
    ("truth", "message"),
    [
        ("t,x,y,theta\n", "truth.csv: expected at least one truth row after the header"),
        ("t,x,y,theta\n0.0,1.7e308,0.0,0.0\n",
         "truth.csv: line 2, column 2 (x): expected a number within +-1e+150"),
    ],
)  # fmt: skip
def test_a_truth_file_without_rows_or_with_values_too_large_is_one_line(
    tmp_path: Path,
    cli,
    truth: str,
    message: str,  # type: ignore[no-untyped-def]
) -> None:
    """Both used to end badly (a traceback; an RMSE that overflowed to inf): now one line,
    exit 2, nothing written."""
    path = write_q2b_as_data(tmp_path)
    (tmp_path / "truth.csv").write_text(truth)
    r = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert r.code == 2
    assert r.err.strip().splitlines() == [r.err.strip()] and message in r.err, r.err
    assert not (tmp_path / "out").exists()


def test_plaza2_import_reproduces_the_committed_conversion(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    for root, mat in ((PLAZA, "Plaza2_.mat"), (PLAZA.parent / "plaza1", "Plaza1_.mat")):
        out = tmp_path / mat
        r = cli("import", "plaza", str(root / mat), "--out", str(out))
        assert r.code == 0, r.err
        for name in ("scenario.toml", "controls.csv", "measurements.csv", "truth.csv"):
            assert (out / name).read_bytes() == (root / "data" / name).read_bytes(), (mat, name)
    (tmp_path / "bad.mat").write_bytes(b"not a MATLAB file")
    r = cli("import", "plaza", str(tmp_path / "bad.mat"), "--out", str(tmp_path / "q"))
    assert r.code == 2 and "cannot read a MATLAB file" in r.err and len(r.err.splitlines()) == 1
    assert not (tmp_path / "q").exists()
    # the import never writes over a folder that is not its own
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    r = cli("import", "plaza", str(PLAZA / "Plaza2_.mat"), "--out", str(other / "notes.txt"))
    assert r.code == 2 and (other / "notes.txt").read_text() == "keep me"


@pytest.fixture(scope="module")
def plaza_records() -> dict[str, object]:
    sc = load(str(PLAZA / "data"))
    out = {f: run(load(str(PLAZA / "data"), [f"filter.type={f}"])) for f in ("ekf", "ukf", "pf")}
    out["dead reckoning"] = run(load(str(PLAZA / "data"), ["sensors[0].gate=1e-9"]))
    out["scenario"] = sc
    return out


def test_plaza2_position_rmse_within_the_target(plaza_records) -> None:  # type: ignore[no-untyped-def]
    rmse = {k: summarize(v)["rmse_position_m"] for k, v in plaza_records.items() if k != "scenario"}
    # deterministic on this log (the PF's stream is seeded): EKF 0.358 m, UKF 0.352 m
    # measured; the PF 0.54 m with its seed and 0.37-0.53 m with seeds 1-3. Bounds a few
    # per cent over what was measured: a change of the method moves them, a CPU's
    # rounding does not (the README's table pins the digits)
    assert 0.33 < rmse["ekf"] < 0.37 and 0.33 < rmse["ukf"] < 0.37, rmse
    assert rmse["pf"] < 0.6, rmse
    assert 30 < rmse["dead reckoning"] < 34, rmse  # the odometry alone drifts ~32 m
    s = summarize(plaza_records["ekf"])
    assert s["mean_nees"] is None and "NEES left out" in s["truth"]
    assert s["updates_rejected"] == 0 and s["updates_applied"] == 1816
    dr = plaza_records["dead reckoning"]
    assert (dr.event == REJECTED).sum() == 1816 and np.isfinite(dr.nis[dr.event == REJECTED]).all()


def test_plaza2_bias_is_estimated_from_the_data_and_reads_long(plaza_records) -> None:  # type: ignore[no-untyped-def]
    rec = plaza_records["ekf"]
    assert rec.state_names == ("x", "y", "theta", "turn_bias", "bias_0", "scale_0")
    # the ranges read long (the data set's README: 2 to 4 m): a scale of about 7% over
    # the 20-50 m to the beacons, little left for the bias
    b, k = rec.mean[-1, 4], rec.mean[-1, 5]
    assert 0.05 < k < 0.09 and abs(b) < 1.5


def plaza_ablation(tmp_path: Path) -> tuple[list[float], float]:
    """The README's ablation on Plaza2 (EKF position RMSE, m), each step adding to the one
    before: unbiased ranges with a 1 m noise and the odometry trusted, then the range
    bias as a state, a 1.5 m noise, the gate, the range scale as a state, and the
    odometry's heading-rate bias (the import's defaults); and the bias the gate's step
    ends with (before the scale takes its place)."""
    import tomllib

    base = tomllib.loads((PLAZA / "data" / "scenario.toml").read_text())
    for name in ("controls.csv", "measurements.csv", "truth.csv"):
        shutil.copy(PLAZA / "data" / name, tmp_path / name)
    SENSOR = ("estimate_bias", "bias_prior", "bias_walk", "gate", "estimate_scale",
              "scale_prior")  # fmt: skip
    MOTION = ("estimate_turn_bias", "turn_bias_prior", "turn_bias_walk", "turn_bias_still")

    def record(keep: tuple[str, ...], noise: float) -> Any:  # type: ignore[no-untyped-def]
        raw = tomllib.loads(toml_out.dumps(base))
        for key in SENSOR:
            if key not in keep:
                raw["sensors"][0].pop(key)
        for key in MOTION:
            if "turn" not in keep:
                raw["motion"].pop(key)
        raw["sensors"][0]["noise_cov"] = [[noise]]
        (tmp_path / "s.toml").write_text(toml_out.dumps(raw))
        return run(load(str(tmp_path / "s.toml")))

    bias = ("estimate_bias", "bias_prior", "bias_walk")
    scale = ("estimate_scale", "scale_prior")
    kinds = [((), 1.0), (bias, 1.0), (bias, 2.25), ((*bias, "gate"), 2.25),
             ((*bias, "gate", *scale), 2.25), ((*bias, "gate", *scale, "turn"), 2.25)]  # fmt: skip
    recs = [record(keep, noise) for keep, noise in kinds]
    steps = [float(summarize(r)["rmse_position_m"]) for r in recs]
    return steps, float(recs[3].mean[-1, 3])


def test_what_each_step_buys_on_plaza2(tmp_path: Path) -> None:
    steps, bias = plaza_ablation(tmp_path)
    assert 3.5 < steps[0] < 4.5  # trusting the ranges as unbiased: little better than 4 m
    # deterministic; measured 1.018, 0.949, 0.949 m (the gate rejects nothing here)
    assert steps[1] < 1.06 and steps[2] < 0.97 * steps[1] and steps[3] <= steps[2] < 0.99
    assert steps[4] < 0.8 * steps[3] and steps[5] < 0.8 * steps[4]  # each model earns a fifth
    assert 2.0 < bias < 4.0


# -- a linear constant-velocity target from CSV files ------------------------------------

DT = 0.5
A_CV = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
Q_CV = 0.3 * np.kron(np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]]), np.eye(2))
Q_CV = Q_CV[[0, 2, 1, 3]][:, [0, 2, 1, 3]]  # state order x, y, vx, vy
C_CV = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
R_CV = np.array([[0.4, 0.1], [0.1, 0.25]])
M0 = np.array([0.0, 0.0, 1.0, 0.5])
P0 = np.diag([1.0, 1.0, 0.5, 0.5])


def write_cv(tmp: Path, K: int = 40, smooth: bool = False) -> tuple[Path, np.ndarray]:
    rng = np.random.default_rng(11)
    x = M0 + np.linalg.cholesky(P0) @ rng.normal(size=4)
    xs, zs = [x], []
    for _ in range(K):
        x = A_CV @ x + np.linalg.cholesky(Q_CV) @ rng.normal(size=4)
        xs.append(x)
        zs.append(C_CV @ x + np.linalg.cholesky(R_CV) @ rng.normal(size=2))
    t = [(k + 1) * DT for k in range(K)]
    (tmp / "controls.csv").write_text("t\n" + "".join(f"{ti!r}\n" for ti in t))
    (tmp / "measurements.csv").write_text(
        "t,sensor,landmark,px,py\n"
        + "".join(
            f"{ti!r},0,,{z[0]!r},{z[1]!r}\n" for ti, z in zip(t, np.array(zs).tolist(), strict=True)
        )
    )
    raw = {
        "name": "cv-target",
        "dt": DT,
        "data": {"controls": "controls.csv", "measurements": "measurements.csv"},
        "motion": {"type": "linear", "A": A_CV.tolist(), "names": ["x", "y", "vx", "vy"],
                   "process_cov": Q_CV.tolist()},
        "initial": {"state": M0.tolist(), "cov": P0.tolist()},
        "sensors": [{"type": "linear", "C": C_CV.tolist(), "names": ["px", "py"],
                     "noise_cov": R_CV.tolist()}],
        "filter": {"type": "kf", "smooth": smooth},
    }  # fmt: skip
    (tmp / "scenario.toml").write_text(toml_out.dumps(raw))
    return tmp / "scenario.toml", np.array(zs)


def test_a_constant_velocity_target_from_csv_equals_a_kf_written_here(tmp_path: Path) -> None:
    path, zs = write_cv(tmp_path)
    rec = run(load(str(path)))
    assert rec.state_names == ("x", "y", "vx", "vy") and rec.u.shape[1] == 0
    m, P = M0.copy(), P0.copy()
    ends = rec.step_end()
    for k, z in enumerate(zs, start=1):
        m, P = A_CV @ m, A_CV @ P @ A_CV.T + Q_CV
        S = C_CV @ P @ C_CV.T + R_CV
        K = P @ C_CV.T @ np.linalg.inv(S)
        m = m + K @ (z - C_CV @ m)
        IKC = np.eye(4) - K @ C_CV
        P = IKC @ P @ IKC.T + K @ R_CV @ K.T
        np.testing.assert_allclose(rec.mean[ends[k]], m, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rec.cov[ends[k]], P, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.t[ends], np.arange(len(zs) + 1) * DT)


def test_the_rts_smoother_on_a_data_run_equals_batch_least_squares(tmp_path: Path) -> None:
    path, zs = write_cv(tmp_path, K=25, smooth=True)
    rec = run(load(str(path)))
    assert rec.smoothed is not None
    ms, Ps = rec.smoothed
    # the MAP trajectory: one linear least-squares problem over x_0..x_K
    K, n = len(zs), 4
    rows, rhs = [], []

    def block(i: int, mat: np.ndarray) -> np.ndarray:
        out = np.zeros((mat.shape[0], (K + 1) * n))
        out[:, i * n : (i + 1) * n] = mat
        return out

    def whiten(cov: np.ndarray) -> np.ndarray:
        return np.linalg.inv(np.linalg.cholesky(cov))

    W0, Wq, Wr = whiten(P0), whiten(Q_CV), whiten(R_CV)
    rows.append(W0 @ block(0, np.eye(n)))
    rhs.append(W0 @ M0)
    for k in range(1, K + 1):
        rows.append(Wq @ (block(k, np.eye(n)) - block(k - 1, A_CV)))
        rhs.append(np.zeros(n))
        rows.append(Wr @ block(k, C_CV))
        rhs.append(Wr @ zs[k - 1])
    J, b = np.vstack(rows), np.concatenate(rhs)
    x_ls = np.linalg.lstsq(J, b, rcond=None)[0].reshape(K + 1, n)
    cov_ls = np.linalg.inv(J.T @ J)
    np.testing.assert_allclose(ms, x_ls, rtol=0, atol=1e-9)
    for k in range(K + 1):
        np.testing.assert_allclose(
            Ps[k], cov_ls[k * n : (k + 1) * n, k * n : (k + 1) * n], atol=1e-9
        )


def test_a_linear_data_run_needs_rows_dt_apart(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    path, _ = write_cv(tmp_path, K=5)
    lines = (tmp_path / "controls.csv").read_text().splitlines()
    lines[3] = "1.6"
    (tmp_path / "controls.csv").write_text("\n".join(lines) + "\n")
    r = cli("run", str(path), "--out", str(tmp_path / "o"))
    assert r.code == 2 and "data.controls" in r.err and "0.5 s apart" in r.err, r.err


def test_odometry_with_an_online_bias_and_a_gate_is_consistent_over_runs(tmp_path: Path) -> None:
    """The new models in the chi-square battery: 100 simulated runs of an odometry robot
    among three range beacons that read 1 m long on average (the bias a state)."""
    from beliefsim.engine.driver import monte_carlo
    from beliefsim.scenarios import from_dict

    raw = {
        "name": "odo-sim", "steps": 300, "dt": 0.1,
        "motion": {"type": "odometry", "distance_noise": 0.05, "turn_noise": 0.05,
                   "turn_per_metre": 0.01, "floor": [0.001, 0.001]},
        "control": {"distance": 0.05, "turn": 0.01},
        "initial": {"state": [0.0, 0.0, 0.0], "cov": (0.01 * np.eye(3)).tolist()},
        "sensors": [{"type": "range", "every": 5,
                     "landmarks": [[5.0, 5.0], [-5.0, 5.0], [0.0, -6.0]], "noise_cov": [[0.25]],
                     "estimate_bias": True, "bias_prior": [1.0, 1.0], "gate": 0.999}],
        "filter": {"type": "ekf"},
    }  # fmt: skip
    sc = from_dict(raw)
    assert sc.state_names == ("x", "y", "theta", "bias_0")
    res = monte_carlo(sc, runs=100, seed=4)
    assert res.engine == "numpy"
    assert res.verdict["verdict"] == "consistent", res.verdict


@pytest.mark.parametrize("flt", ["kf", "ukf", "pf"])
def test_a_simulated_constant_velocity_target_runs_in_the_numpy_engine(flt: str) -> None:
    """A linear model with no inputs and a full per-step process covariance (the
    constant-velocity target) in Monte Carlo: the numpy engine, equal to run by run;
    not the compiled kernels, which scale the noise by dt."""
    from beliefsim.engine import fast
    from beliefsim.engine.batch import run_chunk
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.driver import resolve_engine, run_seeds
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_pf
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_ukf
    from beliefsim.scenarios import from_dict

    raw = {
        "name": "cv-sim", "steps": 80, "dt": DT,
        "motion": {"type": "linear", "A": A_CV.tolist(), "names": ["x", "y", "vx", "vy"],
                   "process_cov": Q_CV.tolist()},
        "initial": {"state": M0.tolist(), "cov": P0.tolist()},
        "sensors": [{"type": "linear", "C": C_CV.tolist(), "names": ["px", "py"],
                     "noise_cov": R_CV.tolist(), "every": 2}],
        "filter": {"type": flt} | ({"particles": 300} if flt == "pf" else {}),
    }  # fmt: skip
    sc = from_dict(raw)
    assert resolve_engine("auto", sc, runs=10**7) == "numpy" and not fast.supports(sc)
    seeds = run_seeds(8, 6)
    batch = {"kf": run_chunk, "ukf": run_chunk_ukf, "pf": run_chunk_pf}[flt]
    got, ref = batch(sc, seeds, 0, keep=True), run_chunk_onerun(sc, seeds, 0, keep=True)
    for key in ("mean", "cov", "truth", "nees", "nis"):
        a, b = ref.kept[key], got.kept[key]
        assert np.array_equal(np.isnan(a), np.isnan(b)), key
        ok = ~np.isnan(a)
        np.testing.assert_allclose(b[ok], a[ok], rtol=1e-9, atol=1e-11, err_msg=key)


@pytest.mark.parametrize("flt", ["kf", "pf"])
def test_a_huge_dt_is_one_line_without_numpy_warnings(cli, tmp_path: Path, flt: str) -> None:  # type: ignore[no-untyped-def]
    """dt = 1e300: Q = dt^2 Sigma_w leaves the doubles; the run stops at the first step
    with the one line that says why (it printed numpy's RuntimeWarnings first; the PF
    logged a weight reset at every update before stopping)."""
    name = "q1" if flt == "kf" else "q2b"
    r = cli("run", name, "--filter", flt, "--set", "dt=1e300", "--out", str(tmp_path / "o"))
    assert r.code == 2
    assert len(r.err.strip().splitlines()) == 1, r.err
    assert "step 1: the estimate's covariance" in r.err and "too large for doubles" in r.err
    assert not (tmp_path / "o").exists()

"""An independent oracle for the EKF-SLAM of the "slam" preset.

What it checks: the run record of `beliefsim run slam` (steps.csv, map.csv, map_trace.csv)
against a second EKF-SLAM written here from the written conventions (SPEC "Build the map",
"Scenario q2a/q2b" and the project's contract for the SLAM filter): differential-drive
prediction with noise on the speed and turn rate, range/bearing updates applied one
measurement at a time in the Joseph form, inverse-observation placement of a landmark at
its first sighting, the first-estimates Jacobians of Huang, Mourikis and Roumeliotis (2008),
and the robot and whole-state NEES. The oracle is fed only the record's own inputs (u_r, u_l
on predict rows) and measurements (z_range, z_bearing with the `landmark` column), and its
estimate, covariance, NEES, innovation, NIS and final map must equal the record's to 1e-9.

Why it is independent: it imports nothing of beliefsim's models, filters, Gaussian or angle
code; the package is only run (as a subprocess, `python -m beliefsim run ...`) and its CSV
files are read back. The constants are the oracle's own and are only checked against the
resolved scenario.toml. The inverse observation's linearised covariance is itself checked
against a Monte Carlo of the range/bearing sensor written here, and that sensor model
against the simulator's measurements of the truth.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

# The oracle's own constants (the "slam" preset's, checked against scenario.toml below).
DT = 0.125
WHEEL_RADIUS = 0.1
WHEELBASE = 0.3
SW = np.array([[0.1, 0.0], [0.0, 0.01]])  # process noise on [v, omega]
RN = np.array([[0.01, 0.0], [0.0, 0.0003]])  # range/bearing measurement noise
MU0 = np.array([10.0, 0.0, 0.0])
MAX_RANGE = 8.0
#: the preset's gate: chi-square(2) at 0.999 is -2 ln(0.001) (closed form in 2 dof)
GATE = -2.0 * math.log(0.001)
STEPS = 400
TOL = 1e-9

ROBOT = ("x", "y", "theta")
P_COLS = tuple(f"P_{ROBOT[a]}_{ROBOT[b]}" for a in range(3) for b in range(a, 3))


def wrap(a: float) -> float:
    """An angle wrapped to [-pi, pi)."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


def sensor_h(pose: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The noise-free range and bearing of landmark m from pose (x, y, theta)."""
    dx, dy = m[0] - pose[0], m[1] - pose[1]
    return np.array([math.hypot(dx, dy), wrap(math.atan2(dy, dx) - pose[2])])


def inverse_observation(pose: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, ...]:
    """The landmark placed by z = (rho, beta) from pose, and its Jacobians G_x, G_z."""
    rho, beta = z
    a = pose[2] + beta
    c, s = math.cos(a), math.sin(a)
    m = np.array([pose[0] + rho * c, pose[1] + rho * s])
    g_x = np.array([[1.0, 0.0, -rho * s], [0.0, 1.0, rho * c]])
    g_z = np.array([[c, -rho * s], [s, rho * c]])
    return m, g_x, g_z


def close(a: float, b: float) -> bool:
    """Equal to TOL, absolute below 1 and relative above; NaN equals NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= TOL * max(1.0, abs(a), abs(b))


def nees_of(e: np.ndarray, p: np.ndarray) -> float:
    """e^T P^-1 e, NaN where P is singular (its Cholesky factorisation fails)."""
    try:
        c = np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        return math.nan
    y = np.linalg.solve(c, e)
    return float(y @ y)


@dataclass
class Slam:
    """A growing-state EKF-SLAM: robot [x, y, theta] then two states per placed landmark."""

    fej: bool
    mu: np.ndarray = field(default_factory=lambda: MU0.copy())
    p: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    at: dict[int, int] = field(default_factory=dict)  # landmark id -> index of its x
    first: dict[int, np.ndarray] = field(default_factory=dict)  # where each was placed
    prior: np.ndarray = field(default_factory=lambda: MU0.copy())  # x_{k|k-1} (FEJ)

    def predict(self, u_r: float, u_l: float) -> None:
        v = WHEEL_RADIUS * (u_r + u_l) / 2.0
        om = (WHEEL_RADIUS / WHEELBASE) * (u_r - u_l)
        x, y, th = self.mu[:3]
        new = np.array([x + DT * v * math.cos(th), y + DT * v * math.sin(th), wrap(th + DT * om)])
        f = np.eye(3)
        if self.fej:
            f[0, 2] = -(new[1] - self.prior[1])
            f[1, 2] = new[0] - self.prior[0]
        else:
            f[0, 2] = -DT * v * math.sin(th)
            f[1, 2] = DT * v * math.cos(th)
        w = np.array([[DT * math.cos(th), 0.0], [DT * math.sin(th), 0.0], [0.0, DT]])
        p = self.p.copy()
        p[:3, :3] = f @ self.p[:3, :3] @ f.T + w @ SW @ w.T
        p[:3, 3:] = f @ self.p[:3, 3:]
        p[3:, :3] = p[:3, 3:].T
        self.p = p
        self.mu = np.concatenate([new, self.mu[3:]])
        self.prior = new.copy()

    def place(self, j: int, z: np.ndarray) -> None:
        assert j not in self.at, f"landmark {j} placed twice"
        m, g_x, g_z = inverse_observation(self.mu[:3], z)
        n = self.mu.size
        p = np.zeros((n + 2, n + 2))
        p[:n, :n] = self.p
        cross = g_x @ self.p[:3, :]  # M with everything already in the state
        p[n:, :n] = cross
        p[:n, n:] = cross.T
        p[n:, n:] = g_x @ self.p[:3, :3] @ g_x.T + g_z @ RN @ g_z.T
        self.p = p
        self.mu = np.concatenate([self.mu, m])
        self.at[j] = n
        self.first[j] = m.copy()

    def update(self, j: int, z: np.ndarray) -> tuple[np.ndarray, float]:
        i = self.at[j]
        m = self.mu[i : i + 2]
        h = sensor_h(self.mu[:3], m)
        nu = z - h
        nu[1] = wrap(nu[1])
        if self.fej:  # the landmark where placed, the pose at this step's prior
            dx, dy = self.first[j] - self.prior[:2]
        else:
            dx, dy = m - self.mu[:2]
        q = dx * dx + dy * dy
        r = math.sqrt(q)
        n = self.mu.size
        hm = np.zeros((2, n))
        hm[:, :3] = [[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]]
        hm[:, i : i + 2] = [[dx / r, dy / r], [-dy / q, dx / q]]
        s = hm @ self.p @ hm.T + RN
        k = self.p @ hm.T @ np.linalg.inv(s)
        mu = self.mu + k @ nu
        mu[2] = wrap(mu[2])
        a = np.eye(n) - k @ hm
        p = a @ self.p @ a.T + k @ RN @ k.T
        nis = float(nu @ np.linalg.solve(s, nu))
        if nis <= GATE:  # the gate: a measurement beyond it leaves the belief as it was
            self.p = 0.5 * (p + p.T)
            self.mu = mu
        return nu, nis


def fnum(cell: str) -> float:
    return float(cell) if cell != "" else math.nan


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def run_cli(out: Path, seed: int, *sets: str) -> Path:
    args = [
        sys.executable,
        "-m",
        "beliefsim",
        "run",
        "slam",
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--set",
        f"steps={STEPS}",
    ]
    for s in sets:
        args += ["--set", s]
    subprocess.run(args, check=True, capture_output=True, text=True)
    return out


def check_constants(root: Path, jacobians: str) -> list[tuple[float, float]]:
    """The oracle's constants are the resolved scenario's; returns the truth map."""
    sc = tomllib.loads((root / "scenario.toml").read_text())
    assert sc["dt"] == DT and sc["steps"] == STEPS
    assert sc["motion"]["type"] == "diff_drive"
    assert sc["motion"]["wheel_radius"] == WHEEL_RADIUS
    assert sc["motion"]["wheelbase"] == WHEELBASE
    assert sc["initial"]["state"] == MU0.tolist()
    assert np.array_equal(sc["initial"]["cov"], np.zeros((3, 3)))
    f = sc["filter"]
    assert f["type"] == "ekf" and f["jacobians"] == jacobians
    assert f["process_noise_scale"] == 1.0 and f["measurement_noise_scale"] == 1.0
    assert np.array_equal(f["process_noise_cov"], SW)
    assert np.array_equal(f["measurement_noise_cov"], [RN])
    (s,) = sc["sensors"]
    assert s["type"] == "range_bearing" and s["estimate_landmarks"] is True
    assert np.array_equal(s["noise_cov"], RN) and s["max_range"] == MAX_RANGE
    assert s["gate"] == 0.999
    return [tuple(m) for m in s["landmarks"]]


def replay_and_compare(root: Path, fej: bool) -> None:
    """Run the oracle on the record's inputs and compare every row and the final map."""
    truth_map = check_constants(root, "first_estimates" if fej else "standard")
    rows = read_csv(root / "steps.csv")
    slam = Slam(fej=fej)
    bad: list[str] = []
    reported: dict[int, list[int]] = {}

    def cmp(line: int, col: str, mine: float, theirs: float) -> None:
        if not close(mine, theirs):
            bad.append(
                f"steps.csv line {line} (k={rows[line - 2]['k']}, "
                f"{rows[line - 2]['event']}) {col}: oracle {mine!r} record {theirs!r}"
            )

    for i, row in enumerate(rows):
        line = i + 2
        ev = row["event"]
        z = np.array([fnum(row["z_range"]), fnum(row["z_bearing"])])
        nu_nis: tuple[np.ndarray, float] | None = None
        if ev == "init":
            assert i == 0
        elif ev == "predict":
            slam.predict(float(row["u_r"]), float(row["u_l"]))
        elif ev in ("new_landmark", "update", "rejected"):
            # a rejected row's landmark is empty (SPEC); its true_landmark says which
            j = int(row["landmark"] if ev != "rejected" else row["true_landmark"])
            assert ev != "rejected" or row["landmark"] == ""
            reported.setdefault(int(row["k"]), []).append(j)
            if ev == "new_landmark":
                slam.place(j, z)
            else:
                nu_nis = slam.update(j, z)
                assert (nu_nis[1] > GATE) == (ev == "rejected"), (line, nu_nis[1])
        else:
            pytest.fail(f"line {line}: unexpected event {ev!r}")
        for a, s in enumerate(ROBOT):
            cmp(line, f"est_{s}", float(slam.mu[a]), fnum(row[f"est_{s}"]))
        for a in range(3):
            for b in range(a, 3):
                col = f"P_{ROBOT[a]}_{ROBOT[b]}"
                cmp(line, col, float(slam.p[a, b]), fnum(row[col]))
        true = np.array([fnum(row[f"true_{s}"]) for s in ROBOT])
        e = true - slam.mu[:3]
        e[2] = wrap(e[2])
        cmp(line, "nees", nees_of(e, slam.p[:3, :3]), fnum(row["nees"]))
        e_all = np.zeros(slam.mu.size)
        e_all[:3] = e
        for j, idx in slam.at.items():
            e_all[idx : idx + 2] = np.asarray(truth_map[j]) - slam.mu[idx : idx + 2]
        cmp(line, "nees_map", nees_of(e_all, slam.p), fnum(row["nees_map"]))
        if nu_nis is not None:
            cmp(line, "nu_range", float(nu_nis[0][0]), fnum(row["nu_range"]))
            cmp(line, "nu_bearing", float(nu_nis[0][1]), fnum(row["nu_bearing"]))
            cmp(line, "nis", nu_nis[1], fnum(row["nis"]))

    # the measurements of one report come in landmark order
    for k, ids in reported.items():
        assert ids == sorted(ids) and len(set(ids)) == len(ids), f"k={k}: order {ids}"

    maps = read_csv(root / "map.csv")
    assert sorted(int(r["landmark"]) for r in maps) == sorted(slam.at)
    for r in maps:
        j = int(r["landmark"])
        i = slam.at[j]
        mine = {
            "x": slam.mu[i],
            "y": slam.mu[i + 1],
            "P_x_x": slam.p[i, i],
            "P_x_y": slam.p[i, i + 1],
            "P_y_y": slam.p[i + 1, i + 1],
        }
        for col, v in mine.items():
            if not close(float(v), float(r[col])):
                bad.append(f"map.csv landmark {j} {col}: oracle {v!r} record {r[col]!r}")
    assert not bad, f"{len(bad)} mismatches, first ones:\n" + "\n".join(bad[:20])


@pytest.fixture(scope="module")
def standard_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_cli(tmp_path_factory.mktemp("slam") / "std3", 3)


@pytest.fixture(scope="module")
def fej_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_cli(
        tmp_path_factory.mktemp("slam") / "fej5", 5, 'filter.jacobians="first_estimates"'
    )


def test_standard_jacobians_seed3(standard_run: Path) -> None:
    replay_and_compare(standard_run, fej=False)


def test_first_estimates_seed5(fej_run: Path) -> None:
    replay_and_compare(fej_run, fej=True)


def sample_cov_with_se(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample cross-covariance of columns of a and b, and its standard error (from the
    spread of the centred products, so it needs no assumption on their distribution)."""
    ca, cb = a - a.mean(axis=0), b - b.mean(axis=0)
    prod = ca[:, :, None] * cb[:, None, :]
    n = a.shape[0]
    return prod.mean(axis=0), prod.std(axis=0, ddof=1) / math.sqrt(n)


def test_inverse_observation_against_sensor_monte_carlo(standard_run: Path) -> None:
    rng = np.random.default_rng(20240611)
    n = 200_000
    pose0 = np.array([10.3, 0.4, 0.35])
    m_true = np.array([13.7, 4.6])
    p_rr = np.array([[0.004, 0.001, 0.0004], [0.001, 0.003, -0.0002], [0.0004, -0.0002, 0.0005]])
    z0 = sensor_h(pose0, m_true)
    poses = rng.multivariate_normal(pose0, p_rr, size=n)
    zs = z0 + rng.multivariate_normal(np.zeros(2), RN, size=n)  # the sensor's draws
    a = poses[:, 2] + zs[:, 1]
    ms = poses[:, :2] + zs[:, :1] * np.stack([np.cos(a), np.sin(a)], axis=1)
    m_lin, g_x, g_z = inverse_observation(pose0, z0)
    p_mm = g_x @ p_rr @ g_x.T + g_z @ RN @ g_z.T
    p_mr = g_x @ p_rr
    c_mm, se_mm = sample_cov_with_se(ms, ms)
    c_mr, se_mr = sample_cov_with_se(ms, poses)
    # Tolerance: 5 standard errors of each sample (cross-)covariance element (n = 2e5 gives
    # a relative standard error of about sqrt(2/n) = 3e-3), so a correct formula fails with
    # probability ~1e-6 per element; the seed is fixed anyway. The linearisation error is
    # far below that: the noise is small (the angle th + beta has std ~0.03 rad, rho ~5 m),
    # so the second-order terms are O(sigma_angle^2) ~ 1e-3 of each element, i.e. < 1 SE.
    assert np.all(np.abs(c_mm - p_mm) <= 5 * se_mm), (c_mm, p_mm, se_mm)
    assert np.all(np.abs(c_mr - p_mr) <= 5 * se_mr), (c_mr, p_mr, se_mr)
    assert np.allclose(ms.mean(axis=0), m_lin, atol=5 * np.sqrt(np.diag(p_mm) / n) + 1e-3)
    assert np.allclose(m_lin, m_true, atol=1e-12)  # the inverse of the sensor model
    # the check has teeth: a sign error in G_x's heading column or a dropped G_z R G_z^T
    wrong = g_x.copy()
    wrong[:, 2] *= -1
    assert np.any(np.abs(c_mr - wrong @ p_rr) > 5 * se_mr)
    assert np.any(np.abs(c_mm - g_x @ p_rr @ g_x.T) > 5 * se_mm)

    # The sensor model above is the simulator's: its measurements of the truth (pose and
    # map) differ from sensor_h by N(0, RN) noise; sum of r^T RN^-1 r ~ chi2(2N).
    rows = read_csv(standard_run / "steps.csv")
    truth_map = check_constants(standard_run, "standard")
    res = []
    for r in rows:
        if r["event"] in ("update", "new_landmark"):
            true = np.array([float(r[f"true_{s}"]) for s in ROBOT])
            m = np.asarray(truth_map[int(r["true_landmark"])])
            d = np.array([float(r["z_range"]), float(r["z_bearing"])]) - sensor_h(true, m)
            d[1] = wrap(d[1])
            res.append(d)
    res_a = np.array(res)
    chi2 = float(np.einsum("ni,ij,nj->", res_a, np.linalg.inv(RN), res_a))
    dof = 2 * len(res_a)
    assert abs(chi2 - dof) < 5 * math.sqrt(2 * dof), (chi2, dof)
    assert np.all(np.abs(res_a.mean(axis=0)) < 5 * np.sqrt(np.diag(RN) / len(res_a)))

    # The record's first placed landmark: map_trace.csv at its report (no update before it
    # in that report) equals the linearised placement from that row's estimate and z.
    first = next(r for r in rows if r["event"] == "new_landmark")
    same_k = [r for r in rows if r["k"] == first["k"] and r["event"] == "update"]
    assert not same_k  # at the first report every landmark seen is new
    pose = np.array([float(first[f"est_{s}"]) for s in ROBOT])
    pr = np.zeros((3, 3))
    for a_ in range(3):
        for b_ in range(a_, 3):
            pr[a_, b_] = pr[b_, a_] = float(first[f"P_{ROBOT[a_]}_{ROBOT[b_]}"])
    z = np.array([float(first["z_range"]), float(first["z_bearing"])])
    m_rec, gx, gz = inverse_observation(pose, z)
    pm = gx @ pr @ gx.T + gz @ RN @ gz.T
    trace = read_csv(standard_run / "map_trace.csv")
    t_row = next(r for r in trace if r["k"] == first["k"] and r["landmark"] == first["landmark"])
    mine = [m_rec[0], m_rec[1], pm[0, 0], pm[0, 1], pm[1, 1]]
    theirs = [float(t_row[c]) for c in ("x", "y", "P_x_x", "P_x_y", "P_y_y")]
    assert all(close(float(a_), b_) for a_, b_ in zip(mine, theirs, strict=True)), (mine, theirs)


def test_record_reread(tmp_path: Path) -> None:
    root = run_cli(tmp_path / "rec", 3)
    truth_map = check_constants(root, "standard")
    rows = read_csv(root / "steps.csv")
    maps = read_csv(root / "map.csv")
    created = {int(r["landmark"]): float(r["t"]) for r in rows if r["event"] == "new_landmark"}
    n_new = sum(r["event"] == "new_landmark" for r in rows)
    assert n_new == len(created)  # each placed once
    assert sorted(int(r["landmark"]) for r in maps) == sorted(created)
    assert len(maps) == len(created)
    for r in maps:
        j = int(r["landmark"])
        assert float(r["created_t"]) == created[j]
        n_upd = sum(s["event"] == "update" and int(s["landmark"]) == j for s in rows)
        assert int(r["updates"]) == n_upd, (j, r["updates"], n_upd)
        assert r["true_landmark"] == str(j)  # known correspondences
    # known correspondences: the filter's id is the truth's index; each report measures
    # every landmark within max_range of the true pose (detection 1, no clutter)
    by_k: dict[int, list[int]] = {}
    pose_at: dict[int, np.ndarray] = {}
    for r in rows:
        if r["event"] in ("update", "new_landmark", "rejected"):
            assert r["landmark"] == (r["true_landmark"] if r["event"] != "rejected" else "")
            k = int(r["k"])
            by_k.setdefault(k, []).append(int(r["true_landmark"]))
            pose_at[k] = np.array([float(r["true_x"]), float(r["true_y"])])
    for r in rows:
        k = int(r["k"])
        if r["event"] == "predict" and k % 8 == 0:
            pose = np.array([float(r["true_x"]), float(r["true_y"])])
            dist = [math.dist(pose, m) for m in truth_map]
            assert all(abs(d - MAX_RANGE) > 1e-9 for d in dist)
            want = [j for j, d in enumerate(dist) if d < MAX_RANGE]
            assert by_k.get(k, []) == want, (k, by_k.get(k), want)
    assert set(by_k) <= set(range(0, STEPS + 1, 8))

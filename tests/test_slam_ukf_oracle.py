"""An independent oracle for the UKF-SLAM of the "slam" preset (`filter.type = "ukf"`).

What it checks: the run record of `beliefsim run slam --set filter.type=ukf` (steps.csv,
map.csv, map_trace.csv) against a second UKF-SLAM written here from the written
specification only (decision 0026, with decision 0019, docs/the-system.md and the SPEC for
the model, the placement, the gate and the record): scaled sigma points from the
eigen-decomposition of each step's block, angles differenced with wrapping and averaged
about the first sigma point; the predict on [robot, process noise] with the noise on the
speed and turn rate inside the differential drive, the map carried by F* = P_(r-,r) P_rr^+;
the placement on [robot, z] with the inverse observation, the rest carried by
G* = P_(M,r) P_rr^+; the update on [robot, landmark] with P_(x,z) = P_(x,c) P_cc^+ P_(c,z)
(the block's own rows as computed), K from a Cholesky solve, P - K S K^T; and the sensor's
gate on the NIS. The oracle is fed only the record's inputs (u_r, u_l) and measurements
(z_range, z_bearing, `landmark`), and its estimate, covariance, innovation, NIS, NEES and
map (at the end and after every report) must equal the record's to 1e-9.

Why it is independent: it imports nothing of beliefsim (no filter, model, Gaussian or angle
code); the package is only run as a subprocess (`python -m beliefsim run ...`) and its CSV
files are read back. The constants are the oracle's own, checked against scenario.toml.

Three cases: the preset (seed 3, 300 steps; the first sighting at k = 8); a sensor that
reports every step, so three landmarks are placed at k = 1 where P_rr is singular (rank 2:
no y variance yet), which the pseudo-inverses must handle; and a filter with no process
noise, where P_rr = 0 exactly at every placement and update (G* = F* = 0, the robot is
never moved by the map).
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
#: the UKF's defaults (decision 0026; the resolved scenario states them)
ALPHA, BETA, KAPPA = 1.0, 2.0, 0.0
STEPS = 300
TOL = 1e-9

ROBOT = ("x", "y", "theta")
MAP_COLS = ("x", "y", "P_x_x", "P_x_y", "P_y_y")


def wrap(a):
    """Angles wrapped to [-pi, pi) (scalar or array)."""
    return a - 2.0 * np.pi * np.floor((a + np.pi) / (2.0 * np.pi))


# --- the unscented transform ------------------------------------------------------------


def sigma_points(m: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scaled sigma points of N(m, P) (rows: X_0, X_+i, X_-i) and their weights Wm, Wc."""
    n = m.size
    lam = ALPHA**2 * (n + KAPPA) - n
    vals, vecs = np.linalg.eigh(0.5 * (p + p.T))
    cols = vecs * np.sqrt(np.maximum(vals, 0.0))  # s_i = column i
    g = math.sqrt(n + lam)
    x = np.vstack([m, m + g * cols.T, m - g * cols.T])
    wm = np.full(2 * n + 1, 1.0 / (2.0 * (n + lam)))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = wm[0] + 1.0 - ALPHA**2 + BETA
    return x, wm, wc


def deviations(x: np.ndarray, ref: np.ndarray, angles: list[int]) -> np.ndarray:
    """x (-) ref row by row, the angular components wrapped."""
    d = x - ref
    d[:, angles] = wrap(d[:, angles])
    return d


def ut_mean(y: np.ndarray, wm: np.ndarray, angles: list[int]) -> np.ndarray:
    """The weighted mean about the first sigma point; its angles wrapped."""
    m = y[0] + wm @ deviations(y, y[0], angles)
    m[angles] = wrap(m[angles])
    return m


def pinv(a: np.ndarray) -> np.ndarray:
    return np.linalg.pinv(0.5 * (a + a.T))


# --- the models (SPEC q2a/q2b and "Build the map") --------------------------------------


def drive(x: np.ndarray, u_r: float, u_l: float, w: np.ndarray) -> np.ndarray:
    """Differential drive, explicit Euler, noise on the speed and turn rate."""
    v = WHEEL_RADIUS * (u_r + u_l) / 2.0 + w[0]
    om = (WHEEL_RADIUS / WHEELBASE) * (u_r - u_l) + w[1]
    return np.array(
        [x[0] + DT * v * math.cos(x[2]), x[1] + DT * v * math.sin(x[2]), x[2] + DT * om]
    )


def sensor_h(pose: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The noise-free range and bearing of landmark m from pose (x, y, theta)."""
    dx, dy = m[0] - pose[0], m[1] - pose[1]
    return np.array([math.hypot(dx, dy), wrap(math.atan2(dy, dx) - pose[2])])


def inverse_observation(pose: np.ndarray, z: np.ndarray) -> np.ndarray:
    a = pose[2] + z[1]
    return np.array([pose[0] + z[0] * math.cos(a), pose[1] + z[0] * math.sin(a)])


# --- the filter ---------------------------------------------------------------------------


@dataclass
class UkfSlam:
    """UKF-SLAM on a growing state: robot [x, y, theta] then two entries per placed landmark
    (the padded state's unplaced slots are zero rows and columns, which every product and
    the regressions leave zero, so they need not be carried)."""

    sw: np.ndarray
    mu: np.ndarray = field(default_factory=lambda: MU0.copy())
    p: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    at: dict[int, int] = field(default_factory=dict)  # landmark id -> index of its x

    def predict(self, u_r: float, u_l: float) -> None:
        prr = self.p[:3, :3]
        c_mean = np.concatenate([self.mu[:3], np.zeros(2)])
        c_cov = np.zeros((5, 5))
        c_cov[:3, :3] = prr
        c_cov[3:, 3:] = self.sw
        x, wm, wc = sigma_points(c_mean, c_cov)
        y = np.array([drive(xi[:3], u_r, u_l, xi[3:]) for xi in x])
        ybar = ut_mean(y, wm, [2])
        dy = deviations(y, ybar, [2])
        dx = deviations(x[:, :3], self.mu[:3], [2])
        p_new = (wc[:, None] * dy).T @ dy
        p_yx = (wc[:, None] * dy).T @ dx  # P_(r-, r)
        f_star = p_yx @ pinv(prr)
        p = self.p.copy()
        p[:3, :3] = 0.5 * (p_new + p_new.T)
        p[:3, 3:] = f_star @ self.p[:3, 3:]
        p[3:, :3] = p[:3, 3:].T
        self.p = p
        self.mu = np.concatenate([ybar, self.mu[3:]])

    def place(self, j: int, z: np.ndarray) -> None:
        assert j not in self.at, f"landmark {j} placed twice"
        prr = self.p[:3, :3]
        c_mean = np.concatenate([self.mu[:3], z])
        c_cov = np.zeros((5, 5))
        c_cov[:3, :3] = prr
        c_cov[3:, 3:] = RN
        x, wm, wc = sigma_points(c_mean, c_cov)
        ms = np.array([inverse_observation(xi[:3], xi[3:]) for xi in x])
        mbar = ut_mean(ms, wm, [])
        dm = ms - mbar
        dx = deviations(x[:, :3], self.mu[:3], [2])
        p_mm = (wc[:, None] * dm).T @ dm
        p_mr = (wc[:, None] * dm).T @ dx
        cross = (p_mr @ pinv(prr)) @ self.p[:3, :]  # G* P_(r, *)
        n = self.mu.size
        p = np.zeros((n + 2, n + 2))
        p[:n, :n] = self.p
        p[n:, :n] = cross
        p[:n, n:] = cross.T
        p[n:, n:] = 0.5 * (p_mm + p_mm.T)
        self.p = p
        self.mu = np.concatenate([self.mu, mbar])
        self.at[j] = n

    def update(self, j: int, z: np.ndarray) -> tuple[np.ndarray, float]:
        i = self.at[j]
        c = [0, 1, 2, i, i + 1]
        c_mean = self.mu[c]
        c_cov = self.p[np.ix_(c, c)]
        x, wm, wc = sigma_points(c_mean, c_cov)
        zs = np.array([sensor_h(xi[:3], xi[3:]) for xi in x])
        zbar = ut_mean(zs, wm, [1])
        dz = deviations(zs, zbar, [1])
        dx = deviations(x, c_mean, [2])
        s = (wc[:, None] * dz).T @ dz + RN
        s = 0.5 * (s + s.T)
        p_cz = (wc[:, None] * dx).T @ dz
        p_xz = self.p[:, c] @ pinv(c_cov) @ p_cz
        p_xz[c] = p_cz  # the block's own rows as computed
        nu = z - zbar
        nu[1] = wrap(nu[1])
        chol = np.linalg.cholesky(s)
        k = np.linalg.solve(chol.T, np.linalg.solve(chol, p_xz.T)).T  # P_xz S^-1
        y = np.linalg.solve(chol, nu)
        nis = float(y @ y)
        if nis <= GATE:  # beyond the gate the belief keeps its prior
            mu = self.mu + k @ nu
            mu[2] = wrap(mu[2])
            p = self.p - k @ s @ k.T
            self.mu, self.p = mu, 0.5 * (p + p.T)
        return nu, nis

    def landmark(self, j: int) -> list[float]:
        i = self.at[j]
        return [
            self.mu[i],
            self.mu[i + 1],
            self.p[i, i],
            self.p[i, i + 1],
            self.p[i + 1, i + 1],
        ]


# --- the record ---------------------------------------------------------------------------


def fnum(cell: str) -> float:
    return float(cell) if cell != "" else math.nan


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def run_cli(out: Path, seed: int, *sets: str, steps: int = STEPS) -> Path:
    args = [sys.executable, "-m", "beliefsim", "run", "slam", "--seed", str(seed)]
    args += ["--out", str(out), "--set", f"steps={steps}", "--set", "filter.type=ukf"]
    for s in sets:
        args += ["--set", s]
    subprocess.run(args, check=True, capture_output=True, text=True)
    return out


def check_constants(root: Path, every: int, sw: np.ndarray) -> list[tuple[float, float]]:
    """The oracle's constants are the resolved scenario's; returns the truth map."""
    sc = tomllib.loads((root / "scenario.toml").read_text())
    assert sc["dt"] == DT
    assert sc["motion"]["type"] == "diff_drive"
    assert sc["motion"]["wheel_radius"] == WHEEL_RADIUS
    assert sc["motion"]["wheelbase"] == WHEELBASE
    assert np.array_equal(sc["motion"]["noise_cov"], SW)  # the truth's noise
    assert sc["initial"]["state"] == MU0.tolist()
    assert np.array_equal(sc["initial"]["cov"], np.zeros((3, 3)))
    f = sc["filter"]
    assert f["type"] == "ukf" and f["jacobians"] == "standard"
    assert (f["alpha"], f["beta"], f["kappa"]) == (ALPHA, BETA, KAPPA)
    assert f["process_noise_scale"] == 1.0 and f["measurement_noise_scale"] == 1.0
    assert np.array_equal(f["process_noise_cov"], sw)
    assert np.array_equal(f["measurement_noise_cov"], [RN])
    (s,) = sc["sensors"]
    assert s["type"] == "range_bearing" and s["estimate_landmarks"] is True
    assert np.array_equal(s["noise_cov"], RN) and s["max_range"] == MAX_RANGE
    assert s["gate"] == 0.999 and s["every"] == every
    assert s.get("association", "known") == "known"
    return [tuple(m) for m in s["landmarks"]]


def nees_of(e: np.ndarray, p: np.ndarray) -> float:
    """e^T P^-1 e, NaN where P is singular (its Cholesky factorisation fails)."""
    try:
        c = np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        return math.nan
    y = np.linalg.solve(c, e)
    return float(y @ y)


class Diff:
    """Collects mismatches and the largest differences seen, per kind of quantity.

    Tolerance: a mean (m, rad) or a scalar (nu, NIS, NEES) equals to 1e-9, absolute below 1
    and relative above (positions reach 25 m, NIS and NEES hundreds). A covariance entry
    P_ab equals to 1e-9 relative to its scale sqrt(P_aa P_bb) (absolute 1e-15 on top, for
    the exact-zero entries of a start known exactly): an absolute 1e-9 would be loose on
    entries of 1e-4, and a plain relative test would fail on off-diagonal entries that are
    rounding noise around 0 (such as -3.6e-37 at k = 1)."""

    def __init__(self) -> None:
        self.bad: list[str] = []
        self.worst: dict[str, float] = {}

    def note(self, kind: str, err: float) -> None:
        self.worst[kind] = max(self.worst.get(kind, 0.0), err)

    def scalar(self, where: str, kind: str, mine: float, theirs: float) -> None:
        if math.isnan(mine) or math.isnan(theirs):
            if not (math.isnan(mine) and math.isnan(theirs)):
                self.bad.append(f"{where} {kind}: oracle {mine!r} record {theirs!r}")
            return
        err = abs(mine - theirs) / max(1.0, abs(mine), abs(theirs))
        self.note(kind, err)
        if err > TOL:
            self.bad.append(f"{where} {kind}: oracle {mine!r} record {theirs!r}")

    def cov(self, where: str, kind: str, mine: float, theirs: float, scale: float) -> None:
        err = abs(mine - theirs)
        self.note(kind + " (abs)", err)
        self.note(kind + " (rel. to scale)", err / scale if scale > 0 else 0.0)
        if err > TOL * scale + 1e-15:
            self.bad.append(f"{where} {kind}: oracle {mine!r} record {theirs!r} scale {scale}")


def replay_and_compare(root: Path, every: int, sw: np.ndarray) -> dict[str, float]:
    """Run the oracle on the record's inputs; compare every row, the map trace and the map."""
    truth_map = check_constants(root, every, sw)
    rows = read_csv(root / "steps.csv")
    slam = UkfSlam(sw=sw)
    d = Diff()
    after_report: dict[int, dict[int, list[float]]] = {}
    n_rejected = 0

    for i, row in enumerate(rows):
        where = f"steps.csv line {i + 2} (k={row['k']}, {row['event']})"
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
            if ev == "new_landmark":
                slam.place(j, z)
            else:
                nu_nis = slam.update(j, z)
                assert (nu_nis[1] > GATE) == (ev == "rejected"), (where, nu_nis[1])
                n_rejected += ev == "rejected"
            after_report[int(row["k"])] = {m: slam.landmark(m) for m in slam.at}
        else:
            pytest.fail(f"{where}: unexpected event {ev!r}")
        for a, s in enumerate(ROBOT):
            d.scalar(where, f"est_{s}", float(slam.mu[a]), fnum(row[f"est_{s}"]))
        for a in range(3):
            for b in range(a, 3):
                col = f"P_{ROBOT[a]}_{ROBOT[b]}"
                scale = math.sqrt(slam.p[a, a] * slam.p[b, b])
                d.cov(where, "robot P", float(slam.p[a, b]), fnum(row[col]), scale)
        true = np.array([fnum(row[f"true_{s}"]) for s in ROBOT])
        e = true - slam.mu[:3]
        e[2] = wrap(e[2])
        d.scalar(where, "nees", nees_of(e, slam.p[:3, :3]), fnum(row["nees"]))
        e_all = np.zeros(slam.mu.size)
        e_all[:3] = e
        for j, idx in slam.at.items():
            e_all[idx : idx + 2] = np.asarray(truth_map[j]) - slam.mu[idx : idx + 2]
        d.scalar(where, "nees_map", nees_of(e_all, slam.p), fnum(row["nees_map"]))
        if nu_nis is not None:
            d.scalar(where, "nu_range", float(nu_nis[0][0]), fnum(row["nu_range"]))
            d.scalar(where, "nu_bearing", float(nu_nis[0][1]), fnum(row["nu_bearing"]))
            d.scalar(where, "nis", nu_nis[1], fnum(row["nis"]))

    def cmp_landmark(where: str, mine: list[float], theirs: dict[str, str]) -> None:
        d.scalar(where, "map mean", mine[0], float(theirs["x"]))
        d.scalar(where, "map mean", mine[1], float(theirs["y"]))
        sx, sy = math.sqrt(mine[2]), math.sqrt(mine[4])
        for v, col, scale in zip(mine[2:], MAP_COLS[2:], (sx * sx, sx * sy, sy * sy), strict=True):
            d.cov(where, "map P", v, float(theirs[col]), scale)

    # map_trace.csv: every placed landmark after each report
    trace = read_csv(root / "map_trace.csv")
    seen: dict[int, set[int]] = {}
    for r in trace:
        k, j = int(r["k"]), int(r["landmark"])
        assert k in after_report and j in after_report[k], (k, j)
        seen.setdefault(k, set()).add(j)
        cmp_landmark(f"map_trace.csv k={k} landmark {j}", after_report[k][j], r)
    assert {k: set(v) for k, v in after_report.items()} == seen  # none missing

    maps = read_csv(root / "map.csv")
    assert sorted(int(r["landmark"]) for r in maps) == sorted(slam.at)
    for r in maps:
        j = int(r["landmark"])
        cmp_landmark(f"map.csv landmark {j}", slam.landmark(j), r)
    assert not d.bad, f"{len(d.bad)} mismatches, first ones:\n" + "\n".join(d.bad[:20])
    d.worst["rejected rows"] = n_rejected
    return d.worst


def _report(name: str, worst: dict[str, float]) -> None:
    print(f"\n{name}: " + ", ".join(f"{k} {v:.2e}" for k, v in sorted(worst.items())))


def test_preset_seed3(tmp_path: Path) -> None:
    root = run_cli(tmp_path / "ukf3", 3)
    rows = read_csv(root / "steps.csv")
    first = next(r for r in rows if r["event"] == "new_landmark")
    assert first["k"] == "8"  # the first report
    _report("preset seed 3", replay_and_compare(root, 8, SW))


def test_first_sighting_at_step_one(tmp_path: Path) -> None:
    """A sensor every step: three landmarks placed at k = 1, where P_rr has rank 2 (one
    predict from a known start heading east: no y variance), so G* needs P_rr^+."""
    root = run_cli(tmp_path / "ukf-every1", 4, "sensors[0].every=1")
    rows = read_csv(root / "steps.csv")
    at_1 = [r for r in rows if r["k"] == "1" and r["event"] == "new_landmark"]
    assert len(at_1) >= 1
    assert float(at_1[0]["P_y_y"]) == 0.0  # singular P_rr at the first placement
    _report("every step, seed 4", replay_and_compare(root, 1, SW))


def test_robot_known_exactly(tmp_path: Path) -> None:
    """No process noise in the filter: P_rr = 0 at every step, every pseudo-inverse is of a
    zero robot block; the map is placed and updated with the robot held fixed."""
    zero = np.zeros((2, 2))
    root = run_cli(tmp_path / "ukf-exact", 3, "filter.process_noise_cov=[[0.0,0.0],[0.0,0.0]]")
    rows = read_csv(root / "steps.csv")
    assert all(float(r[f"P_{a}_{b}"]) == 0.0 for r in rows for a, b in [("x", "x"), ("y", "y")])
    _report("zero process noise, seed 3", replay_and_compare(root, 8, zero))


def test_full_preset_two_loops_seed7(tmp_path: Path) -> None:
    """The preset's own length (2012 steps, two loops): the heading passes pi four times,
    so every wrapped difference and mean about the first sigma point is exercised."""
    root = run_cli(tmp_path / "ukf7", 7, steps=2012)
    rows = read_csv(root / "steps.csv")
    headings = np.array([float(r["est_theta"]) for r in rows])
    assert np.all((headings >= -math.pi) & (headings < math.pi))
    assert np.sum(np.abs(np.diff(headings)) > math.pi) >= 3  # it wrapped
    _report("full preset, seed 7", replay_and_compare(root, 8, SW))

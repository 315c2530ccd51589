"""Models written in Python and named in scenario files (``type = "python"``, ``model =
"module:Class"``, ``params``): on recorded data as on simulated runs, through the
command line and the API alike, carried by records, each step's own dt, the smoother on
nonlinear data, and the user's mistakes named (README "Your own models")."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import beliefsim as bs
from beliefsim.errors import ModelError
from beliefsim.record.model import PREDICT
from conftest import assert_refused

ROOT = Path(__file__).resolve().parents[1]
PENDULUM = ROOT / "examples" / "pendulum"

CV_MODULE = '''
import numpy as np

SEEN_DT = []


class CV:
    """Constant velocity in the plane, its per-step covariance given whole."""

    state_names = ("x", "y", "vx", "vy")
    input_names = ()

    def __init__(self, q):
        self.noise_cov = q

    def _A(self, dt):
        return np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def f(self, x, u, w=None, *, dt):
        SEEN_DT.append(dt)
        out = x @ self._A(dt).T
        return out if w is None else out + w

    def F_x(self, x, u, *, dt):
        return self._A(dt)

    def F_w(self, x, u, *, dt):
        return np.eye(4)


class Position:
    names = ("px", "py")

    def __init__(self, r):
        self.noise_cov = r

    def h(self, x):
        return x[..., :2]

    def H(self, x):
        return np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
'''

Q = [[0.002, 0.0, 0.004, 0.0], [0.0, 0.002, 0.0, 0.004], [0.004, 0.0, 0.01, 0.0],
     [0.0, 0.004, 0.0, 0.01]]  # fmt: skip
R = [[0.09, 0.01], [0.01, 0.04]]
DT = 0.5


def _cv_files(folder: Path, dts: np.ndarray) -> None:
    """A target's log: controls (times only), position fixes at every other step, truth."""
    rng = np.random.default_rng(11)
    t = np.concatenate([[0.0], np.cumsum(dts)])
    x = np.zeros((len(t), 4))
    x[0] = (0.0, 0.0, 1.0, 0.5)
    for k, dt in enumerate(dts):
        A = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        x[k + 1] = A @ x[k] + rng.multivariate_normal(np.zeros(4), Q)
    (folder / "controls.csv").write_text("t\n" + "".join(f"{v!r}\n" for v in t[1:].tolist()))
    meas = ["t,sensor,landmark,px,py"]
    for k in range(1, len(t), 2):
        z = x[k, :2] + rng.multivariate_normal(np.zeros(2), R)
        meas.append(f"{float(t[k])!r},0,,{float(z[0])!r},{float(z[1])!r}")
    (folder / "measurements.csv").write_text("\n".join(meas) + "\n")
    rows = [",".join(repr(float(v)) for v in (tk, *xk)) for tk, xk in zip(t, x, strict=True)]
    (folder / "truth.csv").write_text("t,x,y,vx,vy\n" + "\n".join(rows) + "\n")


def _cv_scenario(motion: str, sensor: str) -> str:
    return textwrap.dedent(f"""\
        name = "cv"
        dt = {DT}
        [data]
        controls = "controls.csv"
        measurements = "measurements.csv"
        truth = "truth.csv"
        [motion]
        {motion}
        [initial]
        state = [0.0, 0.0, 1.0, 0.5]
        cov = [[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]
        [[sensors]]
        {sensor}
        [filter]
        type = "ekf"
        smooth = true
        """)


def test_a_constant_velocity_class_on_csv_data_equals_the_built_in_linear_model(
    tmp_path: Path,
) -> None:
    """Filter and RTS smoother to 1e-12: the class's f on the stack, its Jacobians, the
    data run's steps, all as the built-in linear model's on the same files."""
    _cv_files(tmp_path, np.full(60, DT))
    (tmp_path / "cv_models.py").write_text(CV_MODULE)
    A = f"[[1.0, 0, {DT}, 0], [0, 1.0, 0, {DT}], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]"
    built_in = _cv_scenario(
        f'type = "linear"\nA = {A}\nnames = ["x", "y", "vx", "vy"]\nprocess_cov = {Q}',
        f'type = "linear"\nC = [[1.0, 0, 0, 0], [0, 1.0, 0, 0]]\nnames = ["px", "py"]\n'
        f"noise_cov = {R}",
    )
    mine = _cv_scenario(
        f'type = "python"\nmodel = "cv_models:CV"\nparams = {{ q = {Q} }}',
        f'type = "python"\nmodel = "cv_models:Position"\nparams = {{ r = {R} }}',
    )
    (tmp_path / "linear.toml").write_text(built_in)
    (tmp_path / "mine.toml").write_text(mine)
    a = bs.run(tmp_path / "linear.toml")
    b = bs.run(tmp_path / "mine.toml")
    assert a.smoothed is not None and b.smoothed is not None
    np.testing.assert_allclose(b.mean, a.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.cov, a.cov, rtol=0, atol=1e-12)
    for got, want in zip(b.smoothed, a.smoothed, strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert b.summary["updates_applied"] == a.summary["updates_applied"] == 30


def test_uneven_steps_reach_the_models_dt_and_the_smoother_runs_on_them(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    dts = rng.uniform(0.2, 0.8, 40)
    _cv_files(tmp_path, dts)
    (tmp_path / "cv_models.py").write_text(CV_MODULE)
    text = _cv_scenario(
        f'type = "python"\nmodel = "cv_models:CV"\nparams = {{ q = {Q} }}',
        f'type = "python"\nmodel = "cv_models:Position"\nparams = {{ r = {R} }}',
    ).replace(f"dt = {DT}\n", "")
    (tmp_path / "uneven.toml").write_text(text)
    sc = bs.load_scenario(tmp_path / "uneven.toml")
    seen = sys.modules["cv_models"].SEEN_DT
    seen.clear()
    rec = bs.run(sc)
    steps = np.diff(np.concatenate([[0.0], np.cumsum(dts)]))
    assert set(steps.tolist()) <= set(seen)  # each step's own length reached f
    assert min(seen) < 0.3 and max(seen) > 0.7
    # the smoother's backward step k uses the motion over that step's own length: an
    # oracle written here from the RTS equations, with this step's A
    assert rec.smoothed is not None
    ms, Ps = rec.smoothed
    ends = rec.step_end()
    pred = np.flatnonzero(rec.event == PREDICT)
    m, P = rec.mean[ends], rec.cov[ends]
    mp, Pp = rec.mean[pred], rec.cov[pred]
    for k in (0, 17, len(dts) - 1):
        d = steps[k]
        A = np.array([[1, 0, d, 0], [0, 1, 0, d], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        C = P[k] @ A.T @ np.linalg.inv(Pp[k])
        np.testing.assert_allclose(ms[k], m[k] + C @ (ms[k + 1] - mp[k]), atol=1e-9)
        np.testing.assert_allclose(Ps[k], P[k] + C @ (Ps[k + 1] - Pp[k]) @ C.T, atol=1e-9)


def test_the_pendulum_gives_the_same_bytes_through_the_command_line_and_the_api(
    tmp_path: Path, cli
) -> None:  # type: ignore[no-untyped-def]
    for name in ("pendulum.toml", "data.toml"):
        by_cli, by_api = tmp_path / f"cli-{name}", tmp_path / f"api-{name}"
        res = cli("run", str(PENDULUM / name), "--out", str(by_cli))
        assert res.code == 0, res.err
        bs.run(bs.load_scenario(PENDULUM / name)).save(by_api)
        files = sorted(p.name for p in by_cli.iterdir())
        assert "pendulum_models.py" in files  # the record carries the module
        assert files == sorted(p.name for p in by_api.iterdir())
        for f in files:
            assert (by_cli / f).read_bytes() == (by_api / f).read_bytes(), f
    carried = (tmp_path / "cli-data.toml" / "pendulum_models.py").read_bytes()
    assert carried == (PENDULUM / "pendulum_models.py").read_bytes()


def test_a_record_of_a_named_model_reruns_byte_for_byte_from_a_copy_elsewhere(
    tmp_path: Path,
) -> None:
    """In another process, from another folder, the original example out of reach."""
    first = tmp_path / "first"
    bs.run(bs.load_scenario(PENDULUM / "data.toml")).save(first)
    copy = tmp_path / "elsewhere" / "copy"
    shutil.copytree(first, copy)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    r = subprocess.run(
        [sys.executable, "-m", "beliefsim", "run", str(copy), "--out", str(tmp_path / "again")],
        cwd=cwd, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    for f in sorted(p.name for p in first.iterdir()):
        assert (first / f).read_bytes() == (tmp_path / "again" / f).read_bytes(), f
    assert "smoothed (RTS" in r.stdout


def test_the_data_run_of_the_example_is_what_make_data_writes() -> None:
    r = subprocess.run([sys.executable, "-c", "import make_data, json; "
                        "print(json.dumps(make_data.files()))"],
                       cwd=PENDULUM, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    import json

    for name, text in json.loads(r.stdout).items():
        assert (PENDULUM / "data" / name).read_text(encoding="utf-8") == text, name


def test_validate_says_which_module_it_would_import(cli) -> None:  # type: ignore[no-untyped-def]
    res = cli("validate", str(PENDULUM / "pendulum.toml"))
    assert res.code == 0, res.err
    where = str(PENDULUM / "pendulum_models.py")
    assert f"motion: imports pendulum_models:Pendulum from {where}" in res.out
    assert f"sensors[0]: imports pendulum_models:Horizontal from {where}" in res.out


def test_monte_carlo_workers_rebuild_the_model_from_its_ref(tmp_path: Path) -> None:
    """Two spawned workers (the scenario pickled, the model built again from the module's
    bytes in each) give the batch one process gives."""
    sc = bs.load_scenario(PENDULUM / "pendulum.toml", {"steps": 200})
    one = bs.monte_carlo(sc, runs=64, seed=3, chunk=32)
    two = bs.monte_carlo(sc, runs=64, seed=3, chunk=32, workers=2)
    assert one.summary["mean_anees"] == two.summary["mean_anees"]
    np.testing.assert_array_equal(one.arrays["run_mean_nees"], two.arrays["run_mean_nees"])


# -- the user's mistakes, each named --------------------------------------------------

BAD_MODULE = """
import numpy as np
from pendulum_models import Horizontal, Pendulum


class Raising(Horizontal):
    def h(self, x):
        if np.ndim(x) == 1 and x[0] < 0.7:  # not at the start: during the run
            return self.helper(x)
        return super().h(x)

    def helper(self, x):
        return 1 / 0


class NoH:
    names = ("bob_x",)
    noise_cov = [[0.01]]

    def h(self, x):
        return x[..., :1]


class Nameless:
    noise_cov = [[0.01]]


class Flat(Horizontal):
    def h(self, x):
        return np.sin(x[..., 0])  # (...,) where (..., 1) is due


class WrongF(Pendulum):
    def F_x(self, x, u, *, dt):
        return super().F_x(x, u, dt=dt) * 1.01
"""


@pytest.fixture
def bad(tmp_path: Path) -> Path:
    shutil.copy(PENDULUM / "pendulum_models.py", tmp_path)
    (tmp_path / "badmod.py").write_text(BAD_MODULE)
    return tmp_path


def _with(folder: Path, sensor: str = "", motion: str = "", params: bool = True) -> str:
    text = (PENDULUM / "pendulum.toml").read_text()
    if sensor:
        text = text.replace("pendulum_models:Horizontal", sensor)
    if motion:
        text = text.replace("pendulum_models:Pendulum", motion)
    if not params:
        text = text.replace("params = { length = 1.0, sd = 0.05 }\n", "")
    (folder / "t.toml").write_text(text)
    return str(folder / "t.toml")


@pytest.mark.parametrize(
    ("sensor", "params", "field", "says"),
    [
        ("nomodule:X", True, "sensors[0].model", "got no module named 'nomodule'"),
        ("badmod:Nope", True, "sensors[0].model", "expected a class Nope in module badmod"),
        ("badmod", True, "sensors[0].model", "expected module:Class"),
        ("pendulum_models:Horizontal", True, "", ""),  # control: this one runs
        ("badmod:NoH", False, "badmod.py: NoH", "expected a method H(x), got none"),
        ("badmod:Nameless", False, "sensors[0].model", "Nameless to have names, got none"),
        ("badmod:Flat", True, "badmod.py: Flat.h", "expected an array of shape (1,)"),
    ],
)
def test_each_bad_model_gets_its_one_line(  # type: ignore[no-untyped-def]
    bad: Path, cli, sensor: str, params: bool, field: str, says: str
) -> None:
    out = bad / "out"
    res = cli("run", _with(bad, sensor=sensor, params=params), "--out", str(out))
    if not field:
        assert res.code == 0, res.err
        return
    assert_refused(res, field, says, out)


def test_bad_params_and_a_wrong_jacobian_name_the_class(bad: Path, cli) -> None:  # type: ignore[no-untyped-def]
    text = (PENDULUM / "pendulum.toml").read_text().replace("sd = 0.05", "sdd = 0.05")
    (bad / "p.toml").write_text(text)
    assert_refused(cli("validate", str(bad / "p.toml")), "sensors[0].params",
                   "unexpected keyword argument 'sdd'")  # fmt: skip
    res = cli("run", _with(bad, motion="badmod:WrongF"), "--out", str(bad / "o"))
    assert_refused(res, "badmod.py: WrongF.F_x", "differs from finite differences by")


def test_an_exception_in_the_users_method_shows_their_frames_not_ours(bad: Path, cli) -> None:  # type: ignore[no-untyped-def]
    out = bad / "out"
    res = cli("run", _with(bad, sensor="badmod:Raising"), "--out", str(out))
    assert res.code == 2 and not out.exists()
    lines = res.err.splitlines()
    assert lines[0].endswith("in Raising.h: ZeroDivisionError: division by zero"), lines[0]
    assert "badmod.py" in lines[0]
    assert "in helper\n    return 1 / 0" in res.err
    assert "beliefsim" not in "\n".join(lines[1:]).replace("beliefsim's are hidden", "")
    # the API: the traceback starts at the user's frame
    sc = bs.load_scenario(bad / "t.toml")
    with pytest.raises(ZeroDivisionError) as info:
        bs.run(sc)
    import traceback

    files = [f.filename for f in traceback.extract_tb(info.tb)]
    assert files[-1].endswith("badmod.py")
    assert not any("/beliefsim/" in f for f in files[2:]), files  # the test's, the API's


def test_build_scenario_takes_data_as_files_or_columns(tmp_path: Path) -> None:
    """The same log given as paths and as columns (a dict of arrays) filters the same."""
    sys.path.insert(0, str(PENDULUM))
    try:
        import pendulum_models as pm
    finally:
        sys.path.remove(str(PENDULUM))
    data = PENDULUM / "data"
    kw: dict[str, Any] = {"initial_state": [0.8, 0.0], "smooth": True,
                          "initial_cov": [[0.01, 0.0], [0.0, 0.01]]}  # fmt: skip
    by_path = bs.build_scenario(
        pm.Pendulum(), [pm.Horizontal()],
        data={k: data / f"{k}.csv" for k in ("controls", "measurements", "truth")}, **kw,
    )  # fmt: skip
    import csv

    def columns(name: str) -> dict[str, list[float]]:
        with open(data / f"{name}.csv", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        return {h: [float(r[i]) if r[i] else float("nan") for r in rows[1:]]
                for i, h in enumerate(rows[0])}  # fmt: skip

    by_cols = bs.build_scenario(
        pm.Pendulum(), [pm.Horizontal()],
        data={k: columns(k) for k in ("controls", "measurements", "truth")}, **kw,
    )  # fmt: skip
    a, b = bs.run(by_path), bs.run(by_cols)
    np.testing.assert_array_equal(a.mean, b.mean)
    assert a.smoothed is not None and b.smoothed is not None
    np.testing.assert_array_equal(a.smoothed[0], b.smoothed[0])
    file_run = bs.run(bs.load_scenario(PENDULUM / "data.toml"))
    np.testing.assert_allclose(a.mean, file_run.mean, rtol=0, atol=1e-12)
    assert bs.compare(by_cols, ["ekf", "ukf"]).records["ukf"].summary["updates"] == 160
    with pytest.raises(ModelError, match=r"sensors\[0\]: expected a model alone on recorded"):
        bs.build_scenario(pm.Pendulum(), [(pm.Horizontal(), 5)], data=by_path.data.paths, **kw)


def test_every_command_takes_a_named_model(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """drive (watched: the pendulum has no inputs to steer), compare, sweep, report."""
    scen = str(PENDULUM / "pendulum.toml")
    keys = ",".join(["wait"] * 30 + ["up", "wait"])
    r = cli("drive", scen, "--keys", keys, "--out", str(tmp_path / "d"))
    assert r.code == 0, r.err
    r = cli("run", scen, "--set", "steps=32", "--out", str(tmp_path / "r"))
    assert r.code == 0, r.err
    for name in ("steps.csv", "summary.json"):  # the arrows steer nothing here
        assert (tmp_path / "d" / name).read_bytes() == (tmp_path / "r" / name).read_bytes()
    r = cli("compare", scen, "--filters", "ekf,ukf", "--set", "steps=200",
            "--out", str(tmp_path / "c"))  # fmt: skip
    assert r.code == 0, r.err
    assert (tmp_path / "c" / "ukf" / "pendulum_models.py").is_file()
    r = cli("sweep", scen, "--grid", "filter.process_noise_scale=1,4", "--runs", "16",
            "--set", "steps=100", "--out", str(tmp_path / "s"), "--quiet")  # fmt: skip
    assert r.code == 0, r.err
    r = cli("report", str(tmp_path / "r"), "--out", str(tmp_path / "r.html"))
    assert r.code == 0, r.err
    assert "pendulum" in (tmp_path / "r.html").read_text(encoding="utf-8")


def test_a_filter_step_on_your_own_arrays_as_beliefsim_models_shows_it() -> None:
    """The example in beliefsim.models' docstring runs as written, and its update is
    the Kalman update written here from the textbook (z - h(mu), S, K, Joseph-free)."""
    import beliefsim.models as models

    doc = models.__doc__ or ""
    block = doc.split("scenario:\n", 1)[1].split("\n\n", 2)
    code = textwrap.dedent("\n\n".join(block[:2]))
    ns: dict[str, Any] = {}
    exec(code, ns)
    belief, info = ns["belief"], ns["info"]
    # the prediction, by hand: diff drive over 0.1 s at 5.0/4.9 rad/s, r 0.1, L 0.5
    v, om = 0.1 * (5.0 + 4.9) / 2, 0.1 / 0.5 * (5.0 - 4.9)
    mu = np.array([0.1 * v, 0.0, 0.1 * om])
    F = np.array([[1, 0, 0], [0, 1, 0.1 * v], [0, 0, 1.0]])
    W = np.array([[0.1, 0], [0, 0], [0, 0.1]])
    P = F @ np.diag([0.1, 0.1, 0.01]) @ F.T + W @ np.diag([0.1, 0.01]) @ W.T
    dx, dy = 5.0 - mu[0], 1.0 - mu[1]
    q = dx * dx + dy * dy
    zhat = np.array([np.sqrt(q), np.arctan2(dy, dx) - mu[2]])
    H = np.array([[-dx / np.sqrt(q), -dy / np.sqrt(q), 0], [dy / q, -dx / q, -1.0]])
    S = H @ P @ H.T + np.diag([0.01, 1e-4])
    K = P @ H.T @ np.linalg.inv(S)
    nu = np.array([5.0, 0.1]) - zhat
    np.testing.assert_allclose(info.innovation, nu, atol=1e-12)
    np.testing.assert_allclose(info.nis, nu @ np.linalg.solve(S, nu), rtol=1e-10)
    np.testing.assert_allclose(belief.mean, mu + K @ nu, atol=1e-12)
    np.testing.assert_allclose(belief.cov, (np.eye(3) - K @ H) @ P, atol=1e-10)
    # a model written in Python joins them: the pendulum's step, its own dt
    sys.path.insert(0, str(PENDULUM))
    try:
        import pendulum_models as pm
    finally:
        sys.path.remove(str(PENDULUM))
    from beliefsim.filters import UKF, Belief

    motion = models.python_motion(pm.Pendulum(), dt=0.01)
    b = Belief.of([0.8, 0.0], np.diag([0.01, 0.01]), motion.angular)
    b, _ = UKF().predict(b, np.zeros(0), motion)
    b, inf = UKF().update(b, [0.7], models.python_sensor(pm.Horizontal()))
    assert np.isfinite(inf.nis) and b.mean.shape == (2,)

"""Models written in Python (beliefsim.build_scenario): a user's copy of the built-in
differential drive and range/bearing sensor filters as they do; a wrong Jacobian is
refused by name; the worked example runs; its record reads back."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import beliefsim as bs
from beliefsim.errors import ModelError
from beliefsim.scenarios import load
from conftest import docs_text

ROOT = Path(__file__).resolve().parents[1]


class MyDiffDrive:
    """The SPEC's differential drive, as a user would write it."""

    state_names = ("x", "y", "theta")
    input_names = ("u_r", "u_l")
    angular = (False, False, True)

    def __init__(self, r: float, L: float, dt: float, noise_cov: list[list[float]]) -> None:
        self.r, self.L, self.dt = r, L, dt
        self.noise_cov = np.array(noise_cov)

    def _speeds(self, u):  # type: ignore[no-untyped-def]
        return self.r * (u[0] + u[1]) / 2, self.r / self.L * (u[0] - u[1])

    def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
        v, om = self._speeds(u)
        if w is not None:
            v, om = v + w[..., 0], om + w[..., 1]
        th = x[..., 2]
        T = self.dt
        return np.stack([x[..., 0] + T * v * np.cos(th), x[..., 1] + T * v * np.sin(th),
                         th + T * om], axis=-1)  # fmt: skip

    def F_x(self, x, u):  # type: ignore[no-untyped-def]
        v, _ = self._speeds(u)
        T = self.dt
        return np.array([[1, 0, -T * v * math.sin(x[2])], [0, 1, T * v * math.cos(x[2])],
                         [0, 0, 1]])  # fmt: skip

    def F_w(self, x, u):  # type: ignore[no-untyped-def]
        T = self.dt
        return np.array([[T * math.cos(x[2]), 0], [T * math.sin(x[2]), 0], [0, T]])


class MyRangeBearing:
    names = ("range", "bearing")
    angular = (False, True)

    def __init__(self, M: list[float], noise_cov: list[list[float]]) -> None:
        self.M, self.noise_cov = np.array(M), np.array(noise_cov)

    def h(self, x):  # type: ignore[no-untyped-def]
        dx, dy = self.M[0] - x[..., 0], self.M[1] - x[..., 1]
        return np.stack([np.hypot(dx, dy), np.arctan2(dy, dx) - x[..., 2]], axis=-1)

    def H(self, x):  # type: ignore[no-untyped-def]
        dx, dy = self.M[0] - x[0], self.M[1] - x[1]
        q = dx * dx + dy * dy
        r = math.sqrt(q)
        return np.array([[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]])


def q2b_by_hand(filter: str = "ekf", motion: object | None = None) -> bs.Scenario:
    sc = load("q2b")
    m, s = sc.motion, sc.sensors[0]
    return bs.build_scenario(
        motion or MyDiffDrive(m.wheel_radius, m.wheelbase, sc.dt, [list(r) for r in m.noise_cov]),
        [(MyRangeBearing(list(s.landmark), [list(r) for r in s.noise_cov]), s.every)],
        initial_state=list(sc.initial_state),
        initial_cov=[list(r) for r in sc.initial_cov],
        steps=sc.steps, dt=sc.dt, control=list(sc.control), filter_type=filter, seed=5,
    )  # fmt: skip


@pytest.mark.parametrize("filter", ["ekf", "ukf"])
def test_a_users_copy_of_the_built_in_models_filters_the_same(filter: str) -> None:
    mine = bs.run(q2b_by_hand(filter))
    built_in = bs.run("q2b", seed=5, filter_type=filter)
    np.testing.assert_allclose(mine.truth, built_in.truth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mine.z, built_in.z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mine.mean, built_in.mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mine.cov, built_in.cov, rtol=0, atol=1e-12)
    assert mine.summary["mean_nees"] == pytest.approx(built_in.summary["mean_nees"], rel=1e-10)


def test_the_particle_filter_and_monte_carlo_run_a_python_model() -> None:
    sc = q2b_by_hand("pf")
    assert bs.run(sc).summary["updates_applied"] > 0
    mc = bs.monte_carlo(q2b_by_hand("ekf"), runs=8, seed=1)
    assert mc.summary["engine"] == "numpy" and mc.summary["mean_anees"] is not None


@pytest.mark.parametrize("flt", ["ekf", "ukf", "pf"])
def test_the_numpy_engine_runs_a_python_model_as_run_by_run(flt: str) -> None:
    """A user's models in the numpy engine (f and h on the stack of runs, Jacobians
    state by state): every mean, covariance, NEES and NIS equal to `beliefsim run` of
    each seed to 1e-9, and to the built-in models' batch to 1e-9."""
    from dataclasses import replace

    from beliefsim.engine.batch import run_chunk
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.driver import run_seeds
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_pf
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_ukf

    sc = replace(q2b_by_hand(flt), steps=200)
    seeds = run_seeds(6, 6)
    batch = {"ekf": run_chunk, "ukf": run_chunk_ukf, "pf": run_chunk_pf}[flt]
    got = batch(sc, seeds, 0, keep=True)
    ref = run_chunk_onerun(sc, seeds, 0, keep=True)
    built_in = batch(load("q2b", [f"filter.type={flt}", "steps=200"]), seeds, 0, keep=True)
    for key in ("mean", "cov", "truth", "nees", "nis"):
        for other in (ref, built_in):
            a, b = other.kept[key], got.kept[key]
            assert np.array_equal(np.isnan(a), np.isnan(b)), key
            ok = ~np.isnan(a)
            np.testing.assert_allclose(b[ok], a[ok], rtol=1e-9, atol=1e-11, err_msg=key)


class WrongJacobian(MyDiffDrive):
    def F_x(self, x, u):  # type: ignore[no-untyped-def]
        F = super().F_x(x, u)
        F[1, 2] *= -1.0  # a sign slip
        return F


def test_a_wrong_jacobian_is_refused_naming_model_method_and_size() -> None:
    sc = load("q2b")
    wrong = WrongJacobian(0.1, 0.3, sc.dt, [[0.1, 0.0], [0.0, 0.01]])
    with pytest.raises(ModelError) as info:
        q2b_by_hand(motion=wrong)
    msg = str(info.value)
    assert "WrongJacobian.F_x" in msg and "entry [1, 2]" in msg
    assert "differs from finite differences by" in msg
    assert msg in docs_text(), msg  # docs/guide/python.md quotes this very message


def test_the_worked_example_runs_and_its_record_reads_back(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "own_model.py")], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "ekf: RMSE" in r.stdout
    rec = bs.load_record(tmp_path / "out" / "own-model")
    assert isinstance(rec, bs.RunRecord) and rec.state_names == ("x", "y", "theta", "v")
    assert rec.plot("trajectory").axes
    assert cli("plot", str(tmp_path / "out" / "own-model"), "--out", str(tmp_path / "f")).code == 0
    again = cli("run", str(tmp_path / "out" / "own-model"), "--out", str(tmp_path / "again"))
    assert again.code == 2 and "build_scenario" in again.err


class FlatF(MyDiffDrive):
    def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
        return super().f(x, u, w)[..., :2]  # forgot the heading


class FlatH(MyRangeBearing):
    names = ("range",)
    angular = (False,)

    def __init__(self, M: list[float]) -> None:
        super().__init__(M, [[0.1]])

    def h(self, x):  # type: ignore[no-untyped-def]
        return super().h(x)[..., 0]  # (...,) where (..., 1) is due

    def H(self, x):  # type: ignore[no-untyped-def]
        return super().H(x)[:1]


class WideH(MyRangeBearing):
    def H(self, x):  # type: ignore[no-untyped-def]
        return super().H(x).T  # (3, 2) where (2, 3) is due


def test_a_wrong_output_shape_names_the_model_the_method_and_both_shapes() -> None:
    """f returning fewer states was blamed on the correct F_x; h returning (...,) ended
    in an IndexError from the adapter; a transposed H is named with both shapes."""
    sc = load("q2b")
    m, s = sc.motion, sc.sensors[0]
    cov = [list(r) for r in m.noise_cov]
    with pytest.raises(ModelError, match=r"FlatF\.f: expected an array of shape \(3,\) "
                       r"\(one next state per state given\), got shape \(2,\)"):  # fmt: skip
        q2b_by_hand(motion=FlatF(m.wheel_radius, m.wheelbase, sc.dt, cov))

    def build(sensor: object) -> bs.Scenario:
        return bs.build_scenario(
            MyDiffDrive(m.wheel_radius, m.wheelbase, sc.dt, cov), [(sensor, 8)],
            initial_state=list(sc.initial_state), initial_cov=[list(r) for r in sc.initial_cov],
            steps=40, dt=sc.dt, control=list(sc.control),
        )  # fmt: skip

    with pytest.raises(ModelError, match=r"FlatH\.h: expected an array of shape \(1,\) "
                       r"\(1 components per state given\), got shape \(\)"):  # fmt: skip
        build(FlatH(list(s.landmark)))
    with pytest.raises(ModelError, match=r"WideH\.H: expected an array of shape \(2, 3\) "
                       r"\(for one state\), got shape \(3, 2\)"):  # fmt: skip
        build(WideH(list(s.landmark), [list(r) for r in s.noise_cov]))


class _Unicycle:
    """A motion written here: x' = x + v cos(theta) dt + w0, y' = y + v sin(theta) dt + w1,
    theta' = theta + omega dt + w2 (its F_w given wrong in one entry when asked)."""

    state_names = ("x", "y", "theta")
    input_names = ("v", "omega")
    angular = (False, False, True)
    noise_cov = np.eye(3) * 0.01

    def __init__(self, bad_w: bool = False) -> None:
        self.bad_w = bad_w

    def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
        out = np.stack([x[..., 0] + u[0] * np.cos(x[..., 2]) * 0.1,
                        x[..., 1] + u[0] * np.sin(x[..., 2]) * 0.1,
                        x[..., 2] + u[1] * 0.1], axis=-1)  # fmt: skip
        return out if w is None else out + w

    def F_x(self, x, u):  # type: ignore[no-untyped-def]
        return np.array([[1.0, 0.0, -u[0] * math.sin(x[2]) * 0.1],
                         [0.0, 1.0, u[0] * math.cos(x[2]) * 0.1], [0.0, 0.0, 1.0]])  # fmt: skip

    def F_w(self, x, u):  # type: ignore[no-untyped-def]
        W = np.eye(3)
        if self.bad_w:
            W[2, 1] = 0.5  # noise on y said to turn the robot
        return W


class _Bearing:
    """A sensor written here: the bearing to (3, 4) from (x, y), H given with the sign of
    its first entry slipped when asked; singular within 0.5 m of the landmark."""

    names = ("b",)
    angular = (True,)
    noise_cov = np.eye(1) * 0.01

    def __init__(self, bad: bool = False) -> None:
        self.bad = bad

    def h(self, x):  # type: ignore[no-untyped-def]
        return np.arctan2(4.0 - x[..., 1], 3.0 - x[..., 0])[..., None] - x[..., 2:3]

    def H(self, x):  # type: ignore[no-untyped-def]
        dx, dy = 3.0 - x[0], 4.0 - x[1]
        q = dx * dx + dy * dy
        return np.array([[(-1.0 if self.bad else 1.0) * dy / q, -dx / q, -1.0]])

    def singularity(self, x):  # type: ignore[no-untyped-def]
        return "on the landmark" if math.hypot(3.0 - x[0], 4.0 - x[1]) < 0.5 else None


def test_the_jacobian_checks_words_name_model_method_entry_and_where() -> None:
    """check_motion and check_sensor's messages in full, their numbers computed here from
    the analytic derivatives: the model's class, the method, the entry, yours against the
    numerical, and the state (and input) rounded to 4 decimals; a singular state is
    skipped, not the end of the check."""
    from beliefsim.models.python import check_motion, check_sensor, python_motion, python_sensor

    x, u = np.array([1.234567, -0.5, 0.765432]), np.array([2.345678, 0.3])
    where = f"x = {np.round(x, 4).tolist()}, u = {np.round(u, 4).tolist()}"
    assert "1.2346" in where and "2.3457" in where
    check_motion(python_motion(_Unicycle(), 0.1), [x], u)  # a right one passes
    with pytest.raises(ModelError) as info:
        check_motion(python_motion(_Unicycle(bad_w=True), 0.1), [x], u)
    assert str(info.value) == (f"_Unicycle.F_w: differs from finite differences by 0.5 at "
                               f"entry [2, 1] (yours 0.5, numerical 0; {where})")  # fmt: skip

    sensor = python_sensor(_Bearing(bad=True))
    on, off = np.array([3.1, 4.1, 0.0]), np.array([0.512345, 1.25, 0.2])
    dx, dy = 3.0 - off[0], 4.0 - off[1]
    right = dy / (dx * dx + dy * dy)
    check_sensor(python_sensor(_Bearing()), [on, off])
    with pytest.raises(ModelError) as info:
        check_sensor(sensor, [on, off])  # the singular state first: skipped, then the bad one
    assert str(info.value) == (
        f"_Bearing.H: differs from finite differences by {2 * right:.3g} at entry [0, 0] "
        f"(yours {-right:.6g}, numerical {right:.6g}; x = [0.5123, 1.25, 0.2])"
    )


@pytest.mark.parametrize(
    ("drop", "says"),
    [("f", "f(x, u, w)"), ("F_x", "F_x(x, u)"), ("F_w", "F_w(x, u)"), ("h", "h(x)"), ("H", "H(x)")],
)
def test_a_missing_method_is_named_with_its_call(drop: str, says: str) -> None:
    from beliefsim.models.python import check_motion, check_sensor, python_motion, python_sensor

    base = _Unicycle if drop in ("f", "F_x", "F_w") else _Bearing
    # a class without the method at all (not one that sets it to None)
    methods = {k: v for k, v in vars(base).items() if k != drop and not k.startswith("__")}
    Lacking = type("Lacking", (), methods)
    x = np.array([0.5, 1.25, 0.2])
    if base is _Unicycle:
        with pytest.raises(ModelError) as info:
            check_motion(python_motion(Lacking(), 0.1), [x], np.array([1.0, 0.1]))
    else:
        with pytest.raises(ModelError) as info:
            check_sensor(python_sensor(Lacking()), [x])
    assert str(info.value) == f"Lacking: expected a method {says}, got none"


def test_a_python_sensors_singularity_masks_a_stack_state_by_state() -> None:
    """The batch form of a user's singularity: one bool per state of a stack, a bool for
    one state, and never singular without a singularity method."""
    from beliefsim.models.python import python_sensor

    sensor = python_sensor(_Bearing())
    X = [np.array([3.1, 0.5, 2.9]), np.array([4.1, 1.0, 4.2]), np.zeros(3)]
    np.testing.assert_array_equal(sensor.singular_entries(X), [True, False, True])
    assert sensor.singular_entries([3.1, 4.1, 0.0]) is True
    assert sensor.singular_entries([0.0, 0.0, 0.0]) is False
    assert sensor.singularity(np.array([3.1, 4.1, 0.0])) == "on the landmark"
    plain = python_sensor(type("Plain", (_Bearing,), {"singularity": None})())
    assert plain.singular_entries(X) is False and plain.singularity(np.zeros(3)) is None


class _WithDt(_Unicycle):
    """The unicycle taking each step's dt as a keyword: it records what it was given."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple[str, float]] = []

    def f(self, x, u, w=None, dt=None):  # type: ignore[no-untyped-def]
        self.seen.append(("f", dt))
        return super().f(x, u, w)

    def F_x(self, x, u, *, dt):  # type: ignore[no-untyped-def]
        self.seen.append(("F_x", dt))
        return super().F_x(x, u)

    def F_w(self, x, u, **kw):  # type: ignore[no-untyped-def]
        self.seen.append(("F_w", kw["dt"]))
        return super().F_w(x, u)


def test_a_python_motion_gets_its_dt_stacks_and_its_words() -> None:
    """The adapter: a method that takes dt (by name, keyword-only or **kwargs) gets the
    step's; f takes a stack of states with one noise, the Jacobians a stack of any depth;
    a wrong shape names the model and method; a model read back without its code says
    how to run it; an angle the model returns as an integer is wrapped, not truncated."""
    from beliefsim.models.python import PyMotion, PySensor, python_motion, python_sensor

    user = _WithDt()
    m = python_motion(user, 0.25)
    x, u = np.array([1.0, 2.0, 0.5]), np.array([1.0, 0.2])
    m.f(x, u), m.F_x(x, u), m.F_w(x, u)
    assert user.seen == [("f", 0.25), ("F_x", 0.25), ("F_w", 0.25)]
    X = np.stack([x, x + 1.0, x - 1.0, 2 * x]).reshape(2, 2, 3)
    assert m.f(X.reshape(4, 3), u, np.array([0.1, 0.0, 0.0])).shape == (4, 3)
    F = m.F_x(X, u)
    assert F.shape == (2, 2, 3, 3)
    np.testing.assert_array_equal(F[1, 0], _Unicycle().F_x(X[1, 0], u))
    assert m.F_w(X, u).shape == (2, 2, 3, 3) and m.Q(X, u).shape == (2, 2, 3, 3)

    class Short(_Unicycle):
        def F_x(self, x, u):  # type: ignore[no-untyped-def]
            return np.eye(2)

        def F_w(self, x, u):  # type: ignore[no-untyped-def]
            return np.eye(3)[:, :2]

    for method, got in (("F_x", "(2, 2)"), ("F_w", "(3, 2)")):
        with pytest.raises(ModelError) as info:
            getattr(python_motion(Short(), 0.1), method)(x, u)
        want = "(3, 3)"
        label = "test_a_python_motion_gets_its_dt_stacks_and_its_words.<locals>.Short"
        assert str(info.value) == (f"{label}.{method}: expected an array of shape {want} (for one "
                                   f"state), got shape {got}")  # fmt: skip
    gone = PyMotion(None, 0.1, np.eye(3), ("x", "y", "theta"), (False, False, True), "Mine")
    with pytest.raises(ModelError) as info:
        gone.f(x, u)
    assert str(info.value) == (
        "Mine: a model written in Python is not stored in a record's scenario.toml; build "
        "the scenario again with beliefsim.build_scenario to run it"
    )
    with pytest.raises(ModelError, match=r"^Yours: a model written in Python"):
        PySensor(None, np.eye(1), ("b",), (True,), "Yours").h(x)

    class IntAngle:
        names, angular, noise_cov = ("b",), (True,), np.eye(1)

        def h(self, x):  # type: ignore[no-untyped-def]
            return np.full((*np.shape(x)[:-1], 1), 4, dtype=np.int64)

        def H(self, x):  # type: ignore[no-untyped-def]
            return np.zeros((1, 3))

    np.testing.assert_allclose(python_sensor(IntAngle()).h(x), [4.0 - 2 * math.pi], rtol=1e-15)


def test_the_jacobian_check_refuses_at_its_tolerance_and_names_a_nan() -> None:
    """The check's rule: refused when an entry differs by more than 1e-4 (1 + |numerical|)
    (1.5e-4 off where the derivative is 0; not 1e-4 of a large entry's size, 0.5 of
    1e5), and a NaN entry is the one named."""
    from beliefsim.models.python import check_motion, python_motion

    x, u = np.array([0.5, 1.25, 0.2]), np.array([1.0, 0.1])

    def off_by(delta: float, entry: tuple[int, int] = (0, 1), scale: float = 1.0):  # type: ignore[no-untyped-def]
        class Off(_Unicycle):
            def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
                out = super().f(x, u, w)
                out[..., 0] = out[..., 0] + (scale - 1.0) * x[..., 1]
                return out

            def F_x(self, x, u):  # type: ignore[no-untyped-def]
                F = super().F_x(x, u)
                F[0, 1] += scale - 1.0
                F[entry] += delta
                return F

        return python_motion(Off(), 0.1)

    with pytest.raises(ModelError, match=r"at entry \[0, 1\]"):
        check_motion(off_by(1.5e-4), [x], u)
    check_motion(off_by(5e-5), [x], u)  # within the tolerance
    check_motion(off_by(0.5, scale=1e5 + 1.0), [x], u)  # 0.5 of 1e5: 5e-6 relative
    with pytest.raises(ModelError, match=r"at entry \[2, 0\] \(yours nan, numerical 0;"):
        check_motion(off_by(math.nan, entry=(2, 0)), [x], u)


class _SpeedNoise(_Unicycle):
    """Noise that scales with the speed: x' = f(x, u) + u_0 w, so F_w = u_0 I."""

    def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
        return super().f(x, u) + (0.0 if w is None else u[0] * w)

    def F_w(self, x, u):  # type: ignore[no-untyped-def]
        return u[0] * np.eye(3)


def test_a_python_models_angles_noise_and_input_dependent_noise_are_its_own() -> None:
    """What the adapters read from a user's class: its angular flags (none when it has
    none), its noise covariance as float64, and F_w at the step's own input (so Q =
    u_0^2 Sigma); the check passes at a state with an entry of exactly 1 (where a step
    scaled by 1 - |x| would vanish)."""
    from beliefsim.models.python import check_motion, python_motion, python_sensor

    m = python_motion(_SpeedNoise(), 0.1)
    assert m.angular == (False, False, True)
    x, u = np.array([1.0, 2.0, 3.1]), np.array([2.0, 0.5])
    np.testing.assert_allclose(m.f(x, u)[2], 3.15 - 2 * math.pi, rtol=1e-14)  # wrapped
    np.testing.assert_array_equal(m.Q(x, u), 4.0 * 0.01 * np.eye(3))
    check_motion(m, [x], u)

    class Plain:
        state_names, input_names, noise_cov = ("a", "b"), (), [[1, 0], [0, 2]]

        def f(self, x, u, w=None):  # type: ignore[no-untyped-def]
            return x + 10.0

        def F_x(self, x, u):  # type: ignore[no-untyped-def]
            return np.eye(2)

        def F_w(self, x, u):  # type: ignore[no-untyped-def]
            return np.eye(2)

    p = python_motion(Plain(), 0.1)
    assert p.angular == (False, False)
    np.testing.assert_array_equal(p.f(np.array([0.0, 0.0]), np.zeros(0)), [10.0, 10.0])
    assert p.noise_cov.dtype == np.float64

    class PlainSensor:
        names, noise_cov = ("r",), [[4]]

        def h(self, x):  # type: ignore[no-untyped-def]
            return x[..., :1] + 10.0

        def H(self, x):  # type: ignore[no-untyped-def]
            return np.array([[1.0, 0.0]])

    s = python_sensor(PlainSensor())
    assert s.angular == (False,) and s.noise_cov.dtype == np.float64
    np.testing.assert_array_equal(s.noise_cov, [[4.0]])
    np.testing.assert_array_equal(s.h(np.array([0.0, 0.0])), [10.0])


def test_a_python_motions_batch_forms_are_its_jacobians_state_by_state() -> None:
    """The numpy engine's forms of a user's motion (entries: one array per state over the
    runs): F_entries and W_entries are F_x and F_w of each run's state, f_entries is f."""
    from beliefsim.models.python import python_motion

    m = python_motion(_SpeedNoise(), 0.1)
    g = np.random.default_rng(3)
    X = g.normal(size=(5, 3))
    u = np.array([1.5, 0.2])
    cols = [X[:, i] for i in range(3)]
    F, W, f = m.F_entries(cols, list(u)), m.W_entries(cols, list(u)), m.f_entries(cols, u, None)
    for k in range(5):
        Fk = _SpeedNoise().F_x(X[k], u)
        np.testing.assert_array_equal([[F[i][j][k] for j in range(3)] for i in range(3)], Fk)
        np.testing.assert_array_equal([[W[i][j][k] for j in range(3)] for i in range(3)],
                                      1.5 * np.eye(3))  # fmt: skip
        np.testing.assert_allclose([f[i][k] for i in range(3)], m.f(X[k], u), rtol=1e-15)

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

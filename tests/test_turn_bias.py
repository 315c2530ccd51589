"""The odometry's heading-rate bias estimated online (models/turn_bias.py; issue 20, "what
real odometry needs"): its motion against the formula written here, its Jacobians
against finite differences, the scenario keys, the numpy engine against the runs one
by one, and on Plaza2 the drift the data set is known for (about 0.0053 rad/s)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from beliefsim.engine.chunks import run_chunk_onerun
from beliefsim.engine.driver import run_seeds
from beliefsim.models.odometry import Odometry
from beliefsim.models.turn_bias import TurnBiased
from beliefsim.scenarios import from_dict, load, read_preset

PLAZA = Path(__file__).resolve().parents[1] / "examples" / "plaza2" / "data"
TB = ["motion.estimate_turn_bias=true", "motion.turn_bias_prior=[0.0, 1e-4]",
      "motion.turn_bias_walk=1e-8"]  # fmt: skip


def _model(dt: float = 0.2) -> TurnBiased:
    return TurnBiased(Odometry(dt, np.eye(2), 0.05, 0.05, 0.01, (1e-3, 2e-3)), 1e-6)


def test_the_motion_is_the_formula() -> None:
    m = _model()
    x = np.array([1.0, -2.0, 0.3, 0.02])  # turn bias 0.02 rad/s
    u = np.array([0.7, 0.1])
    w = np.array([0.5, -1.0, 2.0])
    T = 0.2
    s_d = math.hypot(1e-3, 0.05 * 0.7)
    s_t = math.sqrt(2e-3**2 + (0.05 * 0.1) ** 2 + (0.01 * 0.7) ** 2)
    dth = 0.1 - 0.02 * T + s_t * -1.0
    d = 0.7 + s_d * 0.5
    want = [1.0 + d * math.cos(0.3 + dth / 2), -2.0 + d * math.sin(0.3 + dth / 2), 0.3 + dth,
            0.02 + math.sqrt(T) * 2.0]  # fmt: skip
    np.testing.assert_allclose(m.f(x, u, w), want, rtol=1e-14)
    np.testing.assert_allclose(m.f(x, u), [1.0 + 0.7 * math.cos(0.3 + 0.048),
                                           -2.0 + 0.7 * math.sin(0.3 + 0.048), 0.396, 0.02],
                               rtol=1e-14)  # fmt: skip


def test_jacobians_match_finite_differences() -> None:
    m = _model()
    rng = np.random.default_rng(4)
    for _ in range(10):
        x = np.r_[rng.normal(size=3), 0.01 * rng.normal()]
        u = rng.normal(size=2) * [1, 0.3]
        for J, arg, fn in (
            (m.F_x(x, u), x, lambda a, u=u: m.f(a, u, np.zeros(3))),
            (m.F_w(x, u), np.zeros(3), lambda a, x=x, u=u: m.f(x, u, a)),
        ):
            num = np.empty_like(J)
            for c in range(len(arg)):
                d = np.zeros(len(arg))
                d[c] = 1e-6
                num[:, c] = m.residual(fn(arg + d), fn(arg - d)) / 2e-6
            np.testing.assert_allclose(J, num, atol=1e-7)
        np.testing.assert_allclose(m.Q(x, u), m.F_w(x, u) @ m.noise_cov @ m.F_w(x, u).T)


def test_the_keys_read_back_and_bad_ones_name_the_field(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    sc = load(str(PLAZA / "scenario.toml"))  # the import's defaults estimate it
    assert sc.state_names == ("x", "y", "theta", "turn_bias", "bias_0", "scale_0")
    assert sc.initial_mean()[3] == 0.0 and sc.initial_covariance()[3, 3] == 1e-4
    assert sc.motion.turn_bias_still == 0.05
    back = from_dict(sc.to_dict(), str(PLAZA / "scenario.toml"), PLAZA)
    assert back.motion == sc.motion and back.state_names == sc.state_names
    res = cli("run", "q2b", "--set", "motion.turn_bias_walk=1e-8", "--out", str(tmp_path / "o"))
    assert res.code == 2 and "motion" in res.err and len(res.err.splitlines()) == 1
    res = cli("run", str(PLAZA), "--set", "motion.turn_bias_prior=[0.0, -1.0]",
              "--out", str(tmp_path / "o"))  # fmt: skip
    assert res.code == 2 and "motion.turn_bias_prior" in res.err
    res = cli("run", str(PLAZA), "--set", "motion.estimate_turn_bias=false",
              "--out", str(tmp_path / "o"))  # fmt: skip
    assert res.code == 2 and "estimate_turn_bias = true beside it" in res.err
    assert not (tmp_path / "o").exists()


def test_the_engine_equals_the_runs_one_by_one() -> None:
    raw = read_preset("q2b")
    raw["motion"] = {"type": "odometry", "distance_noise": 0.05, "turn_noise": 0.05,
                     "turn_per_metre": 0.01, "floor": [1e-3, 1e-3], "estimate_turn_bias": True,
                     "turn_bias_prior": [0.0, 1e-4], "turn_bias_walk": 1e-7}  # fmt: skip
    raw["control"] = {"distance": 0.0625, "turn": 0.00625}
    raw["initial"]["cov"] = [[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.001]]  # type: ignore[index]
    raw["steps"] = 200
    sc = from_dict(raw)
    seeds = run_seeds(1, 8)
    from beliefsim.engine.batch import run_chunk

    a = run_chunk(sc, seeds, 0, True)
    b = run_chunk_onerun(sc, seeds, 0, True)
    for k in ("mean", "cov", "nees"):
        np.testing.assert_allclose(a.kept[k], b.kept[k], rtol=1e-9, atol=1e-12, err_msg=k)


def test_plaza2_recovers_the_heading_drift(tmp_path, cli) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "p"
    assert (
        cli("run", str(PLAZA), *[a for t in TB for a in ("--set", t)], "--out", str(out)).code == 0
    )
    rows = list(csv.DictReader(io.StringIO((out / "steps.csv").read_text())))
    late = np.array([float(r["est_turn_bias"]) for r in rows[len(rows) // 4 :]])
    # the odometry reads 0.0053 rad/s too little turn (datasets README): b settles there
    assert -0.0065 < late.mean() < -0.0045
    assert np.all(np.abs(late - late.mean()) < 0.0015)


def test_the_turn_bias_models_edges() -> None:
    """mutmut's survivors of TurnBiased: a walk of zero is a bias held constant (allowed),
    a negative one is refused naming the field; standing still is a distance strictly
    below still_below * dt; its noise covariance is read-only."""
    import pytest

    from beliefsim.errors import ModelError

    odo = Odometry(0.1, np.eye(2), 0.05, 0.05, 0.01, (1e-3, 1e-3))
    assert TurnBiased(odo, 0.0).noise_cov[2, 2] == 0.0
    with pytest.raises(ModelError, match=r"^TurnBiased\.walk: expected a variance >= 0, got -1"):
        TurnBiased(odo, -1.0)
    still = TurnBiased(odo, 1e-6, still_below=0.5)  # 0.5 m/s over 0.1 s: 0.05 m exactly
    assert still.standing(np.array([0.049, 0.0])) and not still.standing(np.array([0.05, 0.0]))
    assert not TurnBiased(odo, 1e-6).standing(np.array([0.0, 0.0]))  # 0: never
    assert not still.noise_cov.flags.writeable

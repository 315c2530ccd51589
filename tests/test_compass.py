"""The compass (``type = "compass"``: z = theta + n), the sensor that went in as one file
(scenarios/kinds/compass.py, its model in models/compass.py): the model against finite
differences and the wrap; the EKF's update against the scalar Kalman update written here;
its table read, written back and refused; the numpy engine equal to run by run; a
Monte Carlo batch consistent where the model is right."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import beliefsim as bs
from beliefsim.errors import ScenarioError
from beliefsim.models.compass import Compass
from beliefsim.record.model import UPDATE
from beliefsim.scenarios import dumps, from_dict, load
from conftest import assert_refused

SD = 0.05  # rad


def _with_compass(preset: str = "q2b", every: int = 4, **extra: object) -> dict:  # type: ignore[type-arg]
    from beliefsim.scenarios import read_preset

    raw = read_preset(preset)
    raw["sensors"].append({"type": "compass", "every": every, "noise_cov": [[SD**2]], **extra})
    return raw


def test_the_model_is_the_heading_and_its_jacobian_a_unit_row() -> None:
    c = Compass(np.array([[SD**2]]))
    x = np.array([1.0, 2.0, 3.1, 0.4])
    assert c.h(x).tolist() == [3.1]
    eps = 1e-6
    num = [(c.h(x + eps * np.eye(4)[i]) - c.h(x - eps * np.eye(4)[i]))[0] / (2 * eps)
           for i in range(4)]  # fmt: skip
    np.testing.assert_allclose(c.H(x)[0], num, atol=1e-9)
    assert c.H(x).tolist() == [[0.0, 0.0, 1.0, 0.0]]
    # an innovation across the cut at pi is the short way round
    np.testing.assert_allclose(c.residual(np.array([-3.1]), np.array([3.1])), [2 * math.pi - 6.2])
    stack = np.stack([x, x + 1])
    assert c.h(stack).shape == (2, 1) and c.H(stack).shape == (2, 1, 4)


def test_each_update_is_the_scalar_kalman_update_written_here() -> None:
    rec = bs.run(from_dict(_with_compass(every=3)), seed=4)
    ups = [e for e in np.flatnonzero(rec.event == UPDATE) if rec.sensor[e] == 1]
    assert len(ups) == 1006 // 3
    for e in ups[:5] + ups[-5:]:
        m, P = rec.mean[e - 1], rec.cov[e - 1]  # the belief before this update
        z = rec.z_of(e)[0]
        nu = (z - m[2] + math.pi) % (2 * math.pi) - math.pi
        S = P[2, 2] + SD**2
        K = P[:, 2] / S
        np.testing.assert_allclose(rec.nu_of(e)[0], nu, atol=1e-12)
        np.testing.assert_allclose(rec.nis[e], nu * nu / S, rtol=1e-10)
        want = m + K * nu
        want[2] = (want[2] + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(rec.mean[e], want, atol=1e-10)
        np.testing.assert_allclose(rec.cov[e], P - np.outer(K, P[2, :]), atol=1e-10)


def test_its_table_is_written_back_and_reruns_byte_for_byte(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    sc = from_dict(_with_compass(gate=0.999))
    text = dumps(sc)
    assert '[[sensors]]\ntype = "compass"\nevery = 4\ngate = 0.999\nnoise_cov = [[0.0025' in text
    (tmp_path / "c.toml").write_text(text)
    a = cli("run", str(tmp_path / "c.toml"), "--out", str(tmp_path / "a"))
    b = cli("run", str(tmp_path / "a"), "--out", str(tmp_path / "b"))
    assert a.code == 0 and b.code == 0, (a.err, b.err)
    for name in ("steps.csv", "summary.json", "scenario.toml"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    header = (tmp_path / "a" / "steps.csv").read_text().splitlines()[0]
    assert "z_heading" in header and "nu_heading" in header
    ok = cli("validate", str(tmp_path / "c.toml"))
    assert "compass every 4" in ok.out, ok.out


@pytest.mark.parametrize(
    ("change", "field", "says"),
    [
        ({"noise_cov": [[0.1, 0.0], [0.0, 0.1]]}, "sensors[1].noise_cov", "1x1"),
        ({"landmark": [1.0, 2.0]}, "sensors[1].landmark", "unknown key"),
        ({"every": 0}, "sensors[1].every", "positive integer"),
        ({"gate": 1.5}, "sensors[1].gate", "probability"),
    ],
)
def test_a_bad_table_is_named(change: dict, field: str, says: str) -> None:  # type: ignore[type-arg]
    raw = _with_compass()
    raw["sensors"][1] |= change
    with pytest.raises(ScenarioError) as info:
        from_dict(raw)
    assert field in str(info.value) and says in str(info.value), str(info.value)


def test_a_state_without_a_heading_is_refused(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    raw = _with_compass("q1")
    (tmp_path / "q1c.toml").write_text(dumps(from_dict(load("q1").to_dict())).replace(
        "[[sensors]]", '[[sensors]]\ntype = "compass"\nevery = 4\nnoise_cov = [[0.01]]\n\n'
        "[[sensors]]", 1))  # fmt: skip
    assert raw["sensors"][1]["type"] == "compass"
    assert_refused(cli("validate", str(tmp_path / "q1c.toml")), "sensors[0].type",
                   "expected a motion model with a heading")  # fmt: skip


def test_the_numpy_engine_equals_run_by_run_and_the_batch_is_consistent() -> None:
    from beliefsim.engine.batch import run_chunk
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.driver import resolve_engine, run_seeds

    raw = _with_compass("q2a", every=2)
    raw["steps"] = 200
    sc = from_dict(raw)
    assert resolve_engine("auto", sc, runs=1000) == "numpy"
    seeds = run_seeds(5, 6)
    got, ref = run_chunk(sc, seeds, 0, keep=True), run_chunk_onerun(sc, seeds, 0, keep=True)
    for key in ("mean", "cov", "nees", "nis"):
        a, b = ref.kept[key], got.kept[key]
        ok = ~np.isnan(a)
        assert np.array_equal(ok, ~np.isnan(b)), key
        np.testing.assert_allclose(b[ok], a[ok], rtol=1e-9, atol=1e-12, err_msg=key)
    # q2a's linear position fix keeps the EKF near-linear: with the compass it is
    # consistent over 400 runs (its NEES interval holds n = 3)
    mc = bs.monte_carlo(sc, runs=400, seed=2)
    v = mc.summary["verdict"]
    assert v["verdict"] == "consistent", v
    # the mean NIS over every update slot: 25 position fixes (m = 2) and 100 compass
    # readings (m = 1) in 200 steps, so E = (25 * 2 + 100 * 1) / 125 = 1.2; over 400 runs
    # its sd is about sqrt(2 * 150 / 125**2 / 400) < 0.01 (taken loosely: 0.05)
    assert mc.summary["mean_anis"] == pytest.approx(1.2, abs=0.05)

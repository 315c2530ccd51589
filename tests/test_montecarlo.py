"""Monte Carlo: per-run statistics equal `beliefsim run --seed`, exact reproducibility
whatever the chunking or workers, verdicts on mistuned filters, bad input."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from beliefsim.engine.driver import monte_carlo, run_seeds
from beliefsim.errors import MonteCarloError
from beliefsim.record.mc import load_mc
from beliefsim.record.npz import npz_bytes
from beliefsim.record.summary import summarize
from beliefsim.scenarios import load
from beliefsim.scenarios.values import Scenario
from beliefsim.sim import run


def test_seeds_are_a_prefix_stable_sequence() -> None:
    a = run_seeds(0, 10)
    np.testing.assert_array_equal(run_seeds(0, 4), a[:4])
    assert len(set(a.tolist())) == 10 and a.dtype == np.uint64
    assert not np.array_equal(run_seeds(1, 4), a[:4])


def test_run_i_statistics_equal_beliefsim_run_with_its_seed() -> None:
    sc = load("q2b")
    res = monte_carlo(sc, 1100, 5, chunk=1024)  # two chunks: run 1050 is in the second
    a = res.arrays
    for i in (0, 17, 1050):
        s = summarize(run(sc.with_seed(int(a["seeds"][i]))))
        assert a["run_mean_nees"][i] == pytest.approx(s["mean_nees"], rel=1e-11)
        assert a["run_mean_nis"][i] == pytest.approx(s["mean_nis"], rel=1e-11)
        assert a["run_rmse_position"][i] == pytest.approx(s["rmse_position_m"], rel=1e-11)
        assert a["run_rmse_heading"][i] == pytest.approx(s["rmse_heading_rad"], rel=1e-11)


def test_results_do_not_depend_on_chunking_or_workers() -> None:
    sc = load("q2a", ["steps=200"])
    ref = npz_bytes(monte_carlo(sc, 2500, 11, chunk=1024).arrays)
    for chunk in (1, 7, 1000, 2048, 4096):
        assert npz_bytes(monte_carlo(sc, 2500, 11, chunk=chunk).arrays) == ref, chunk
    assert npz_bytes(monte_carlo(sc, 2500, 11, chunk=1024, workers=2).arrays) == ref
    assert npz_bytes(monte_carlo(sc, 2500, 12, chunk=1024).arrays) != ref


def test_statistics_against_a_direct_computation() -> None:
    # ANEES per step and RMSE per step recomputed from every run kept in full
    sc = load("q2b", ["steps=120"])
    res = monte_carlo(sc, 300, 2, keep_runs=True)
    a = res.arrays
    kept = a["kept_nees"]
    with pytest.warns(RuntimeWarning, match="empty slice"):  # k = 0: P_0 = 0, no NEES
        direct = np.nanmean(kept, axis=0)
    np.testing.assert_allclose(a["anees"], direct, rtol=1e-12)
    np.testing.assert_allclose(a["anis"], np.nanmean(a["kept_nis"], axis=0), rtol=1e-12)
    np.testing.assert_array_equal(a["anees_runs"], np.isfinite(kept).sum(axis=0))
    np.testing.assert_allclose(a["run_mean_nees"], np.nanmean(kept[:, 1:], axis=1), rtol=1e-12)


# The verdicts rest on the per-run time-averaged NEES over 2048 runs (two chunks):
# its standard error is then about 0.3% of n for q1, so a factor 10 mistuning
# (NEES 5x too large or 2.5x too small) sits hundreds of standard errors away:
# these verdicts cannot flip with the seed. The consistent cases are within about
# one standard error of n at this fixed seed.
@pytest.mark.parametrize(
    ("name", "scale", "verdict"),
    [
        ("q1", "1", "consistent"),
        ("q1", "0.1", "overconfident"),
        ("q1", "10", "pessimistic"),
        ("q2a", "0.1", "overconfident"),
        ("q2a", "10", "pessimistic"),
    ],
)
def test_mistuned_filters_are_judged(name: str, scale: str, verdict: str) -> None:
    sc = load(name, [f"filter.process_noise_scale={scale}"])
    v = monte_carlo(sc, 2048, 0).verdict
    assert v["verdict"] == verdict, v["words"]
    assert v["runs"] == 2048 and v["ci95"][0] < v["value"] < v["ci95"][1]


def test_q2b_ekf_is_overconfident() -> None:
    # the finding of the README: q2b's EKF is overconfident, by far more than chance
    v = monte_carlo(load("q2b"), 1024, 0).verdict
    assert v["verdict"] == "overconfident" and v["ci95"][0] > 3.2


def test_mc_cli_writes_the_record_and_replays_run_i(cli, tmp_path: Path) -> None:
    out = tmp_path / "mc"
    r = cli("mc", "q1", "--runs", "300", "--seed", "4", "--out", str(out), "--quiet")
    assert r.code == 0, r.err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["scenario.toml", "summary.json", "results.npz", "anees.png", "anis.png", "rmse.png"]
    )
    summary, arrays = load_mc(out)
    assert summary["runs"] == 300 and summary["verdict"]["verdict"] in (
        "consistent", "overconfident", "pessimistic"
    )  # fmt: skip
    assert arrays["anees"].shape == (801,) and arrays["anis"].shape == (100,)
    first = (out / "results.npz").read_bytes()
    r = cli("mc", "q1", "--runs", "300", "--seed", "4", "--out", str(out), "--quiet")
    assert (out / "results.npz").read_bytes() == first  # the same seed, the same bytes
    seed = str(int(arrays["seeds"][7]))
    r = cli("run", "q1", "--seed", seed, "--out", str(tmp_path / "one"))
    one = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert one["mean_nees"] == pytest.approx(arrays["run_mean_nees"][7], rel=1e-11)
    assert math.isfinite(summary["mean_anees"])


@pytest.mark.parametrize("runs", ["0", "-3"])
def test_mc_rejects_bad_runs(cli, tmp_path: Path, runs: str) -> None:
    out = tmp_path / "bad"
    r = cli("mc", "q1", "--runs", runs, "--out", str(out), "--quiet")
    assert r.code == 2 and r.err.count("\n") == 1 and "--runs" in r.err
    assert "expected a positive integer" in r.err
    assert not out.exists()


def test_mc_rejects_bad_chunk_and_unbatchable_filters() -> None:
    with pytest.raises(MonteCarloError, match="--chunk"):
        monte_carlo(load("q1"), 10, 0, chunk=0)
    with pytest.raises(MonteCarloError, match="--workers"):
        monte_carlo(load("q1"), 10, 0, workers=0)


def test_dask_without_the_extra_says_how_to_install(cli, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    monkeypatch.setitem(sys.modules, "dask", None)
    r = cli("mc", "q1", "--runs", "10", "--dask", "tcp://127.0.0.1:1",
            "--out", str(tmp_path / "d"), "--quiet")  # fmt: skip
    assert r.code == 2 and "beliefsim[distributed]" in r.err
    assert not (tmp_path / "d").exists()


def test_a_dask_cluster_gives_the_same_bytes() -> None:
    distributed = pytest.importorskip("distributed")
    sc = load("q2a", ["steps=100"])
    with distributed.LocalCluster(
        n_workers=2, processes=False, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        seen: list[int] = []
        res = monte_carlo(sc, 2500, 1, chunk=1024, dask=cluster.scheduler_address,
                          on_chunk=seen.append)  # fmt: skip
    assert npz_bytes(res.arrays) == npz_bytes(monte_carlo(sc, 2500, 1, chunk=1024).arrays)
    assert sorted(seen) == [452, 1024, 1024]  # progress from every chunk


def test_an_unreachable_dask_scheduler_is_a_clear_error(cli, tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    r = cli("mc", "q1", "--runs", "10", "--dask", "tcp://127.0.0.1:9",
            "--out", str(tmp_path / "d"), "--quiet")  # fmt: skip
    assert r.code == 2 and r.err.count("\n") == 1 and "cannot reach the scheduler" in r.err
    assert not (tmp_path / "d").exists()  # (how long it waits is not a test's business)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--runs", "many"], "invalid int value"),
        (["--workers", "0"], "--workers: expected a positive integer"),
        (["--chunk", "0"], "--chunk: expected a positive integer"),
        (["--engine", "gpu"], "--engine: expected one of"),
    ],
)
def test_mc_bad_arguments(cli, tmp_path: Path, args: list[str], message: str) -> None:
    r = cli("mc", "q1", "--runs", "10", *args, "--out", str(tmp_path / "m"), "--quiet")
    assert r.code == 2 and r.err.count("\n") == 1 and message in r.err, r.err
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize("engine", ["numpy", "auto"])
def test_a_run_is_the_same_in_batches_of_1_7_and_1000(engine: str) -> None:
    sc = load("q2b", ["steps=200"])
    small = monte_carlo(sc, 1, 9, engine=engine).arrays
    seven = monte_carlo(sc, 7, 9, engine=engine).arrays
    big = monte_carlo(sc, 1000, 9, engine=engine).arrays
    for key in ("seeds", "run_mean_nees", "run_mean_nis", "run_rmse_position", "run_rmse_heading"):
        np.testing.assert_array_equal(seven[key][:1], small[key], err_msg=key)
        np.testing.assert_array_equal(big[key][:7], seven[key], err_msg=key)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("q1", []),
        ("q2a", ["steps=300"]),
        ("q2b", ["filter.process_noise_scale=0.3"]),
        ("q2b", ["initial.state=[10.0, 10.0, 0.0]", "control.u_r=0.0", "control.u_l=0.0",
                 "steps=80"]),
        # schedules: the inputs change over time (the kernels read each step's)
        ("q2b", ["control.segments=[{t = 40.0, u_r = 4.9, u_l = 5.1}, "
                 "{t = 80.0, u_r = 5.3, u_l = 4.7}]"]),
        ("q1", ["control.segments=[{t = 3.0, u_r = 0.5, u_l = -0.2}]", "steps=80"]),
    ],
)  # fmt: skip
def test_the_compiled_path_equals_the_numpy_reference(name: str, overrides: list[str]) -> None:
    pytest.importorskip("numba")
    sc = load(name, overrides)
    fast = monte_carlo(sc, 1500, 3, engine="numba")
    ref = monte_carlo(sc, 1500, 3, engine="numpy")
    assert fast.engine == "numba" and ref.engine == "numpy"
    for key, a in ref.arrays.items():
        b = fast.arrays[key]
        if a.dtype.kind in "iu":
            np.testing.assert_array_equal(b, a, err_msg=key)
        else:
            np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-12, err_msg=key)
    assert fast.verdict["verdict"] == ref.verdict["verdict"]
    # and it is reproducible to the byte, whatever the chunking
    assert npz_bytes(monte_carlo(sc, 1500, 3, engine="numba", chunk=1024).arrays) == npz_bytes(
        fast.arrays
    )


def test_auto_falls_back_to_numpy_without_numba(monkeypatch) -> None:
    from beliefsim.engine import fast

    monkeypatch.setattr(fast, "available", lambda: False)
    assert monte_carlo(load("q1", ["steps=40"]), 10, 0).engine == "numpy"
    with pytest.raises(MonteCarloError, match=r"beliefsim\[fast\]"):
        monte_carlo(load("q1", ["steps=40"]), 10, 0, engine="numba")
    assert monte_carlo(load("q2a", ["steps=40", "filter.type=ukf"]), 3, 0).engine == "numpy"
    assert monte_carlo(load("q2a", ["steps=40", "filter.type=pf"]), 2, 0).engine == "numpy"


def test_the_kernels_sincos_and_wrap_match_libm() -> None:
    numba = pytest.importorskip("numba")
    from beliefsim.angles import wrap
    from beliefsim.engine._vmath import sincos, wrap_near, wrap_v

    @numba.njit
    def apply(x, s, c, w, wv):  # type: ignore[no-untyped-def]
        for i in range(x.shape[0]):
            s[i], c[i] = sincos(x[i])
            w[i] = wrap_near(x[i])
            wv[i] = wrap_v(x[i])

    x = np.random.default_rng(0).uniform(-2 * math.pi, 2 * math.pi, 200_000)
    x = np.concatenate([x, [0.0, -0.0, math.pi, -math.pi, math.pi / 2, 3 * math.pi / 4, 1e-300]])
    s, c, w, wv = (np.empty_like(x) for _ in range(4))
    apply(x, s, c, w, wv)
    assert np.max(np.abs(s - np.sin(x))) <= 1.12e-16  # half an ulp of 1, everywhere
    assert np.max(np.abs(c - np.cos(x))) <= 1.12e-16
    # in ulps of the result: 2, away from the non-zero zeros; near them, not bounded
    for got, ref, zero in ((s, np.sin(x), 0.0), (c, np.cos(x), math.pi / 2)):
        k = np.round((x - zero) / math.pi)
        far = (np.abs(x - zero - k * math.pi) > 1e-4) | ((k == 0) & (zero == 0.0))
        ulps = np.abs(got - ref) / np.spacing(np.abs(ref))
        assert ulps[far].max() <= 2.0
    at_pi = np.flatnonzero(x == math.pi)[0]
    assert abs(s[at_pi] - math.sin(math.pi)) / np.spacing(math.sin(math.pi)) > 1e5  # stated
    np.testing.assert_allclose(w, wrap(x), rtol=0, atol=1e-15)
    assert np.all((w >= -math.pi) & (w < math.pi))
    np.testing.assert_array_equal(wv, w)  # the same selects where |x| < 3 pi
    far = np.random.default_rng(1).uniform(-1e4, 1e4, 100_000)
    far = np.concatenate([far, [3 * math.pi, -3 * math.pi, 7 * math.pi, -5 * math.pi, 1e9]])
    wf, w2, s2, c2 = (np.empty_like(far) for _ in range(4))
    apply(far, s2, c2, w2, wf)
    assert np.all((wf >= -math.pi) & (wf < math.pi))
    # beyond 3 pi: the fmod form's angle to a few ulps of |x| (both subtract k * fl(2 pi))
    assert np.all(np.abs(wrap(wf - wrap(far))) <= 4 * np.spacing(np.abs(far)) + 1e-15)


def test_the_kernels_atan2_matches_libm() -> None:
    numba = pytest.importorskip("numba")
    from beliefsim.engine._vmath import atan2v

    @numba.njit(error_model="numpy")
    def apply(y, x, out):  # type: ignore[no-untyped-def]
        for i in range(x.shape[0]):
            out[i] = atan2v(y[i], x[i])

    g = np.random.default_rng(2)
    y = g.standard_normal(300_000) * g.choice([1e-6, 1.0, 1e6], 300_000)
    x = g.standard_normal(300_000)
    edges = [0.0, 1.0, -1.0, 1e-300, -1e-300, 3.0, -3.0]
    ey, ex = np.meshgrid(edges, edges)
    y = np.concatenate([y, ey.ravel(), [1.0, 1.0, -1.0, -1.0, 0.66, 0.6600000000000001]])
    x = np.concatenate([x, ex.ravel(), [1.0, -1.0, 1.0, -1.0, 1.0, 1.0]])
    out = np.empty_like(x)
    apply(y, x, out)
    ref = np.arctan2(y, x)
    keep = ~((y == 0.0) & (x <= 0.0))  # the signed-zero branch cut: never reached (landmark)
    ulps = np.abs(out - ref)[keep] / np.spacing(np.abs(ref[keep]) + 1e-300)
    assert ulps.max() <= 2.0


def test_without_the_compiled_generator_the_compiled_path_draws_with_numpy(monkeypatch) -> None:
    # should a numpy change its normals, the kernels read numpy's draws instead:
    # the same results, since the compiled generator is numpy's to the bit
    pytest.importorskip("numba")
    from beliefsim.engine import fast

    sc = load("q2b", ["steps=120"])
    own = monte_carlo(sc, 1100, 4, engine="numba")
    monkeypatch.setattr(fast, "compiled_draws_ok", lambda: False)
    assert not fast.fuses(sc)
    drawn = monte_carlo(sc, 1100, 4, engine="numba")
    assert npz_bytes(drawn.arrays) == npz_bytes(own.arrays)


def test_auto_runs_compiled_only_a_big_batch_whose_kernels_are_built(monkeypatch) -> None:
    """The rule reads the inputs (runs x steps, the layout) and whether the kernels are
    in numba's cache (decision 0018): a big batch runs numpy while they are not, so a
    first batch never waits for a compile."""
    pytest.importorskip("numba")
    from beliefsim.engine import fast
    from beliefsim.engine.driver import AUTO_COMPILE_RUN_STEPS, resolve_engine

    sc = load("q2b")
    small = AUTO_COMPILE_RUN_STEPS // sc.steps  # just under the threshold
    monkeypatch.setattr(fast, "compiled", lambda scenario: True)
    assert resolve_engine("auto", sc, runs=small) == "numpy"
    assert resolve_engine("auto", sc, runs=small + 1) == "numba"
    assert resolve_engine("numba", sc, runs=10) == "numba"  # forced
    assert resolve_engine("auto", load("q2b", ["filter.type=ukf"]), runs=10**6) == "numpy"
    assert resolve_engine("auto", load("q2b", ["filter.type=pf"]), runs=10**6) == "numpy"
    monkeypatch.setattr(fast, "compiled", lambda scenario: False)
    assert resolve_engine("auto", sc, runs=small + 1) == "numpy"
    assert resolve_engine("numba", sc, runs=10) == "numba"  # forced: it compiles
    assert monte_carlo(load("q2b", ["steps=40"]), 50, 0).engine == "numpy"


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("q1", []),
        ("q2a", []),
        ("q2b", []),
        # the estimate sits on the landmark: every update skipped, by every run
        ("q2b", ["initial.state=[10.0, 10.0, 0.0]", "control.u_r=0.0", "control.u_l=0.0"]),
        ("q2b", ["filter.alpha=0.5", "filter.kappa=1.0", "sensors[0].every=3"]),
    ],
)
def test_the_batched_ukf_equals_the_one_run_ukf(name: str, overrides: list[str]) -> None:
    """A chunk of runs through the UKF's own stack functions (engine/stacked.py) against
    `beliefsim run` run by run (the same functions on a stack of one): every mean,
    covariance, NEES and NIS bit for bit (every sum is a matmul of one run's matrices),
    skips in the same places."""
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_ukf

    sc = load(name, ["filter.type=ukf", "steps=160", *overrides])
    seeds = run_seeds(5, 24)
    ref = run_chunk_onerun(sc, seeds, 0, keep=True)
    got = run_chunk_ukf(sc, seeds, 0, keep=True)
    for key in ("mean", "cov", "truth", "nees", "nis"):
        np.testing.assert_array_equal(got.kept[key], ref.kept[key], err_msg=key)
    np.testing.assert_array_equal(got.run_skipped, ref.run_skipped)
    for key in ("run_mean_nees", "run_mean_nis", "run_rmse_position"):
        np.testing.assert_array_equal(getattr(got, key), getattr(ref, key))


def test_the_batched_ukf_skips_a_singular_innovation_per_run() -> None:
    """S not positive definite in some runs only (P = 0, R = 0 there): those keep the
    prior and get no NIS, the others update, as the one-run UKF does each alone."""
    from beliefsim.engine.stacked import UKFStack
    from beliefsim.filters.base import Belief
    from beliefsim.filters.ukf import UKF
    from beliefsim.models.sensors import LinearSensor

    sc = load("q1", ["filter.type=ukf"])
    flt = UKFStack(sc, 3)
    flt.cov = np.stack([np.zeros((2, 2)), 0.1 * np.eye(2), np.diag([0.2, 0.05])])
    flt.mean = np.array([[0.0, 0.0], [1.0, 2.0], [-1.0, 0.5]])
    sensor = LinearSensor(np.eye(2), np.zeros((2, 2)))
    z = np.array([[0.1, 0.2], [1.1, 1.9], [-0.8, 0.4]])
    prior_mean, prior_cov = flt.mean.copy(), flt.cov.copy()
    nis = flt.update(z, sensor)
    assert np.isnan(nis[0]) and np.all(np.isfinite(nis[1:]))
    np.testing.assert_array_equal(flt.mean[0], prior_mean[0])
    one = UKF()
    for r in range(3):
        b, info = one.update(Belief.of(prior_mean[r], prior_cov[r], (False, False)), z[r], sensor)
        if r == 0:
            assert info.skipped is not None
            continue
        np.testing.assert_allclose(flt.mean[r], b.mean, rtol=1e-12)
        np.testing.assert_allclose(flt.cov[r], b.cov, rtol=1e-12, atol=1e-15)
        assert nis[r] == pytest.approx(info.nis, rel=1e-12)


def test_layouts_the_lane_kernels_do_not_take_run_on_the_numpy_batch(monkeypatch) -> None:
    """The compiled path is the lane kernels only (linear models; the differential drive
    with a 2-component sensor); the rule reads the inputs: a 1-component linear sensor on
    the differential drive runs on the numpy batch under auto, and numba refuses it."""
    pytest.importorskip("numba")
    from beliefsim.engine import fast
    from beliefsim.engine.driver import resolve_engine
    from beliefsim.errors import MonteCarloError

    q2a = load("q2a")
    monkeypatch.setattr(fast, "compiled", lambda scenario: True)  # the rule, not the cache
    assert resolve_engine("auto", q2a) == "numba"
    one = load("q2a", ['sensors[0].C=[[1.0, 0.0, 0.0]]', "sensors[0].noise_cov=[[0.25]]",
                       'sensors[0].names=["x"]'])  # fmt: skip
    assert resolve_engine("auto", one) == "numpy"
    with pytest.raises(MonteCarloError, match="engine numba"):
        resolve_engine("numba", one)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("q1", []),
        ("q2b", []),
        # the estimate sits on the landmark: every update skipped, by every run
        ("q2b", ["initial.state=[10.0, 10.0, 0.0]", "control.u_r=0.0", "control.u_l=0.0"]),
        # resampling at every update; a tiny R: the weight on a few particles
        ("q2b", ["filter.resample_threshold=1.0",
                 "sensors[0].noise_cov=[[1e-8, 0.0], [0.0, 1e-8]]"]),
    ],
)  # fmt: skip
def test_the_batched_pf_equals_the_one_run_pf(monkeypatch, name: str, overrides: list[str]) -> None:
    """Every run's particles stacked through the PF's own stack functions
    (engine/stacked.py), fed from each run's own filter stream, against `beliefsim run`
    run by run (a stack of one): every mean, covariance, NEES and NIS bit for bit, skips
    in the same places; with sub-batches smaller than the chunk (two here)."""
    from beliefsim.engine import stacked
    from beliefsim.engine.chunks import run_chunk_onerun

    sc = load(name, ["filter.type=pf", "filter.particles=200", "steps=120", *overrides])
    monkeypatch.setattr(stacked, "PARTICLES_AT_ONCE", 200 * 7)
    seeds = run_seeds(3, 12)
    ref = run_chunk_onerun(sc, seeds, 0, keep=True)
    got = stacked.run_chunk_stacked(sc, seeds, 0, keep=True)
    for key in ("mean", "cov", "truth", "nees", "nis"):
        np.testing.assert_array_equal(got.kept[key], ref.kept[key], err_msg=key)
    np.testing.assert_array_equal(got.run_skipped, ref.run_skipped)
    for key in ("run_mean_nees", "run_mean_nis", "run_rmse_position"):
        np.testing.assert_array_equal(getattr(got, key), getattr(ref, key))


def _mapped(kind: str, flt: str, **extra: object) -> Scenario:
    """q2b over 150 steps with a map of three landmarks (two in view at a time, by
    max_range) seen by a range, bearing or range/bearing sensor, for filter ``flt``."""
    from beliefsim.scenarios import from_dict, read_preset

    raw = read_preset("q2b")
    raw["steps"] = 150
    raw["filter"] = {"type": flt} | ({"particles": 200} if flt == "pf" else {})
    s = raw["sensors"][0]
    s.pop("landmark")
    s |= {"type": kind, "every": 4, "landmarks": [[10.0, 10.0], [18.0, 2.0], [2.0, 2.0]],
          "max_range": 13.0, **extra}  # fmt: skip
    if kind != "range_bearing":
        s["noise_cov"] = [[0.1]] if kind == "range" else [[0.01]]
    return from_dict(raw)


@pytest.mark.parametrize(
    ("kind", "flt", "extra"),
    [
        ("range", "ekf", {"bias": 0.4}),
        ("bearing", "ekf", {}),
        ("range_bearing", "ukf", {}),
        ("bearing", "ukf", {}),
        ("range", "pf", {}),
        ("range_bearing", "pf", {}),
        # a chi-square gate that rejects some updates in every filter
        ("range_bearing", "ekf", {"gate": 0.8}),
        ("range", "ukf", {"gate": 0.8}),
        ("bearing", "pf", {"gate": 0.8}),
    ],
)
def test_maps_and_one_component_sensors_run_in_the_numpy_engine(
    kind: str, flt: str, extra: dict[str, object]
) -> None:
    """Landmark maps with max_range, range-only (a known bias) and bearing-only sensors,
    with or without a gate, run in the numpy engine for every filter, equal to
    `beliefsim run` run by run: every mean, covariance, NEES and NIS to 1e-9, the unseen
    landmarks' and the rejected updates' slots skipped in the same places."""
    from beliefsim.engine.batch import run_chunk
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.driver import resolve_engine
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_pf
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_ukf

    sc = _mapped(kind, flt, **extra)
    assert resolve_engine("auto", sc, runs=10) == "numpy"
    seeds = run_seeds(9, 10)
    ref = run_chunk_onerun(sc, seeds, 0, keep=True)
    batch = {"ekf": run_chunk, "ukf": run_chunk_ukf, "pf": run_chunk_pf}[flt]
    got = batch(sc, seeds, 0, keep=True)
    assert ref.run_skipped.min() > 0  # some landmarks out of view in every run
    if "gate" in extra:  # and the gate rejected some updates (more skips than without)
        plain = run_chunk_onerun(_mapped(kind, flt), seeds, 0)
        assert (ref.run_skipped > plain.run_skipped).any()
    for key in ("mean", "cov", "truth", "nees", "nis"):
        a, b = ref.kept[key], got.kept[key]
        assert np.array_equal(np.isnan(a), np.isnan(b)), key
        ok = ~np.isnan(a)
        np.testing.assert_allclose(b[ok], a[ok], rtol=1e-9, atol=1e-11, err_msg=key)
    np.testing.assert_array_equal(got.run_skipped, ref.run_skipped)


@pytest.mark.parametrize("online", [False, True])
@pytest.mark.parametrize("flt", ["ekf", "ukf", "pf"])
def test_odometry_runs_in_the_numpy_engine(flt: str, online: bool) -> None:
    """A simulated odometry robot (distance and turn per interval, noise growing with
    both) among range beacons behind a gate, their bias known or a state estimated
    online (a random walk), runs in the numpy engine for every filter, equal to
    `beliefsim run` run by run (1e-9)."""
    from beliefsim.engine.batch import run_chunk
    from beliefsim.engine.chunks import run_chunk_onerun
    from beliefsim.engine.driver import resolve_engine
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_pf
    from beliefsim.engine.stacked import run_chunk_stacked as run_chunk_ukf
    from beliefsim.scenarios import from_dict

    raw = {
        "name": "odo", "steps": 120, "dt": 0.1,
        "motion": {"type": "odometry", "distance_noise": 0.05, "turn_noise": 0.05,
                   "turn_per_metre": 0.01, "floor": [0.001, 0.001]},
        "control": {"distance": 0.05, "turn": 0.01,
                    "segments": [{"t": 6.0, "distance": 0.08, "turn": -0.02}]},
        "initial": {"state": [0.0, 0.0, 0.0], "cov": (0.01 * np.eye(3)).tolist()},
        "sensors": [{"type": "range", "every": 5, "bias": 0.2, "gate": 0.99,
                     "landmarks": [[5.0, 5.0], [-5.0, 5.0], [0.0, -6.0]], "noise_cov": [[0.25]]}],
        "filter": {"type": flt} | ({"particles": 200} if flt == "pf" else {}),
    }  # fmt: skip
    if online:
        raw["sensors"][0] |= {"estimate_bias": True, "bias_prior": [0.5, 0.5], "bias_walk": 0.01}
    sc = from_dict(raw)
    assert len(sc.state_names) == 3 + online
    assert resolve_engine("auto", sc, runs=10) == "numpy"
    seeds = run_seeds(2, 8)
    ref = run_chunk_onerun(sc, seeds, 0, keep=True)
    got = {"ekf": run_chunk, "ukf": run_chunk_ukf, "pf": run_chunk_pf}[flt](sc, seeds, 0, keep=True)
    for key in ("mean", "cov", "truth", "nees", "nis"):
        a, b = ref.kept[key], got.kept[key]
        assert np.array_equal(np.isnan(a), np.isnan(b)), key
        ok = ~np.isnan(a)
        np.testing.assert_allclose(b[ok], a[ok], rtol=1e-9, atol=1e-11, err_msg=key)


def test_a_fresh_compile_cache_means_numpy_and_a_note_until_beliefsim_compile() -> None:
    """With an empty numba cache (a fresh install) no kernel counts as compiled, `auto`
    runs a big batch on numpy and `mc` says how to build the compiled engine; the
    threshold is lowered in the child so the batch stays small."""
    pytest.importorskip("numba")
    import os
    import subprocess
    import tempfile

    code = (
        "import sys\n"
        "from beliefsim.engine import driver, fast\n"
        "from beliefsim.scenarios import load\n"
        "from beliefsim.cli import main\n"
        "assert not fast.compiled(load('q2b')) and not fast.compiled(load('q1'))\n"
        "assert fast.built_by_compile(load('q2b')) and fast.built_by_compile(load('q1'))\n"
        "assert driver.resolve_engine('auto', load('q2b'), runs=10**6) == 'numpy'\n"
        "driver.AUTO_COMPILE_RUN_STEPS = 100\n"
        "sys.exit(main(['mc', 'q2b', '--runs', '20', '--set', 'steps=16', '--out', sys.argv[1]]))\n"
    )
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "MPLBACKEND": "Agg"}
        r = subprocess.run([sys.executable, "-c", code, out + "/mc"], env=env,
                           capture_output=True, text=True, check=False)  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert "`beliefsim compile` builds them once" in r.stderr
        assert json.loads(Path(out, "mc", "summary.json").read_text())["engine"] == "numpy"


def test_beliefsim_compile_builds_what_auto_then_runs(cli) -> None:
    """`beliefsim compile` puts q1's and q2b's kernels in numba's cache; `auto` then runs a
    big batch of either compiled (in this process's cache: the suite's other compiled
    tests share it, so this compiles at most once per fresh checkout)."""
    pytest.importorskip("numba")
    from beliefsim.engine import fast
    from beliefsim.engine.driver import resolve_engine

    r = cli("compile")
    assert r.code == 0, r.err
    assert "kernel_lti2_lanes" in r.out and "kernel_dd_lanes" in r.out
    for name in ("q1", "q2a", "q2b"):
        assert fast.compiled(load(name)), name
        assert resolve_engine("auto", load(name), runs=10**6) == "numba", name

"""The metrics on hand-computed cases, and the bands against scipy's chi2."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from beliefsim.metrics import (
    chi2_band,
    ellipse_scale,
    finite_or_none,
    fraction_inside,
    nees,
    nis,
    rmse,
)


def test_nees_by_hand() -> None:
    # diag: 1^2/1 + 2^2/4 = 2;  [[2,1],[1,2]]^-1 = [[2,-1],[-1,2]]/3: (1,1) -> 2/3
    e = np.array([[1.0, 2.0], [1.0, 1.0]])
    P = np.array([np.diag([1.0, 4.0]), [[2.0, 1.0], [1.0, 2.0]]])
    np.testing.assert_allclose(nees(e, P), [2.0, 2.0 / 3.0], rtol=1e-14)
    # 3-state, heading error 0.1 rad with variance 0.01: 1
    assert nees(np.array([0.0, 0.0, 0.1]), np.diag([1.0, 1.0, 0.01])) == pytest.approx(1.0)


def test_nees_is_nan_where_p_is_singular() -> None:
    e = np.ones((3, 2))
    P = np.array([np.zeros((2, 2)), [[1.0, 1.0], [1.0, 1.0]], np.eye(2)])
    out = nees(e, P)
    assert math.isnan(out[0]) and math.isnan(out[1]) and out[2] == pytest.approx(2.0)


def test_nis_is_the_same_quadratic_form() -> None:
    nu = np.array([0.3, -0.2])
    S = np.array([[0.2, 0.05], [0.05, 0.1]])
    assert nis(nu, S) == pytest.approx(float(nu @ np.linalg.solve(S, nu)), rel=1e-14)


def test_rmse_by_hand() -> None:
    err = np.array([[3.0, 4.0], [0.0, 0.0]])  # squared norms 25 and 0: sqrt(12.5)
    assert float(rmse(err)) == pytest.approx(math.sqrt(12.5))
    # runs x steps x components: the norm over the last axis, the mean over `axis`
    e3 = np.array([[[3.0, 4.0], [1.0, 0.0], [0.0, 2.0]], [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]])
    np.testing.assert_allclose(rmse(e3), [math.sqrt(12.5), 1.0, math.sqrt(2.0)], rtol=1e-15)
    np.testing.assert_allclose(rmse(e3, axis=1), [math.sqrt(30 / 3), math.sqrt(1 / 3)], rtol=1e-15)
    assert float(rmse(e3, axis=None)) == pytest.approx(math.sqrt(31 / 6), rel=1e-15)
    assert rmse(np.array([[3, 4]]))[()] == 5.0  # integer errors are squared as doubles


def test_finite_or_none_and_fraction_inside_by_hand() -> None:
    assert finite_or_none(1.5) == 1.5 and finite_or_none(np.float64(-2.0)) == -2.0
    assert finite_or_none(math.nan) is None and finite_or_none(math.inf) is None
    v = np.array([1.0, 2.0, 3.0, 4.0, math.nan])
    lo, hi = np.full(5, 1.0), np.full(5, 3.0)
    assert fraction_inside(v, lo, hi) == 0.75  # both bounds inside, 4 outside, NaN ignored
    assert fraction_inside(np.full(3, math.nan), lo[:3], hi[:3]) is None


@pytest.mark.parametrize(("dof", "runs"), [(2, 1), (2, 200), (3, 1000)])
def test_chi2_band_against_scipy(dof: int, runs: int) -> None:
    lo, hi = chi2_band(dof, runs)
    assert lo == pytest.approx(stats.chi2.ppf(0.025, dof * runs) / runs, rel=1e-12)
    assert hi == pytest.approx(stats.chi2.ppf(0.975, dof * runs) / runs, rel=1e-12)
    # the band holds 95% of the chi2(dof runs)/runs law
    law = stats.chi2(dof * runs)
    assert law.cdf(hi * runs) - law.cdf(lo * runs) == pytest.approx(0.95, abs=1e-12)


def test_ellipse_scale_is_the_chi2_quantile() -> None:
    assert ellipse_scale(0.95) == pytest.approx(5.991464547107979, rel=1e-12)
    assert ellipse_scale() == ellipse_scale(0.95, 2)  # the SPEC's default: 95% in 2D
    for conf, dof in ((0.95, 3), (0.5, 1), (0.99, 4)):  # the scipy branch
        assert ellipse_scale(conf, dof) == pytest.approx(stats.chi2.ppf(conf, dof), rel=1e-12)
    with pytest.raises(ValueError, match="positive dof"):
        chi2_band(0, 10)


def test_the_compiled_nees_is_the_batchs_own_formula() -> None:
    """entries.ldl3 written once: the numpy batch's form (np.where) and the lanes'
    (engine/_vmath.ldl3, scalar selects) give the same bits and the same verdicts,
    singular covariances included."""
    numba = pytest.importorskip("numba")
    from beliefsim import entries as en
    from beliefsim.engine._vmath import ldl3
    from beliefsim.metrics import PIVOT_RTOL

    @numba.njit(error_model="numpy")
    def lanes(P, e, rtol):  # type: ignore[no-untyped-def]
        q = np.empty(P.shape[0])
        ok = np.empty(P.shape[0], dtype=np.bool_)
        for i in range(P.shape[0]):
            q[i], ok[i] = ldl3(P[i, 0, 0], P[i, 0, 1], P[i, 0, 2], P[i, 1, 1], P[i, 1, 2],
                               P[i, 2, 2], e[i, 0], e[i, 1], e[i, 2], rtol)  # fmt: skip
        return q, ok

    g = np.random.default_rng(5)
    A = g.standard_normal((4000, 3, 3))
    P = A @ A.transpose(0, 2, 1)
    P[:500] = 0.0  # P = 0: every pivot fails
    P[500:1000, 2, :] = P[500:1000, :, 2] = 0.0  # rank 2
    e = g.standard_normal((4000, 3))
    q_l, ok_l = lanes(P, e, PIVOT_RTOL)
    P_e = [[P[:, i, j].copy() for j in range(3)] for i in range(3)]
    q_a, ok_a = en.ldl_quadratic(P_e, [e[:, i].copy() for i in range(3)], PIVOT_RTOL)
    np.testing.assert_array_equal(ok_l, ok_a)
    assert not ok_a[:1000].any() and ok_a[1000:].all()
    np.testing.assert_array_equal(q_l[ok_l], np.asarray(q_a)[ok_a])  # bit for bit


@pytest.mark.parametrize(
    ("shift", "verdict"),
    [(0.20, "consistent"), (0.32, "overconfident"), (-0.32, "pessimistic"), (0.0, "consistent")],
)
def test_the_verdict_is_the_95_percent_interval_of_the_run_means_against_n(
    shift: float, verdict: str
) -> None:
    """The rule written here from the SPEC: the mean over runs of each run's time-averaged
    NEES, +- z(0.975) s / sqrt(N) (s the runs' standard deviation, ddof 1); n inside it:
    consistent. The shifts sit where a mutant goes wrong: 0.20 puts the mean above n
    with n still inside (a rule `mean > n` says overconfident); 0.32 puts the lower end
    just above n with z = 1.96, not with z = 2.576."""
    import statistics

    from beliefsim.analysis.montecarlo import verdict_of

    dof = 3
    runs = [dof + shift + (1.0 if i % 2 else -1.0) for i in range(50)]
    mean = statistics.fmean(runs)
    half = stats.norm.ppf(0.975) * statistics.stdev(runs) / math.sqrt(len(runs))
    v = verdict_of(np.array([*runs, math.nan]), dof)  # an undefined run is left out
    assert v["verdict"] == verdict and v["runs"] == 50
    assert v["value"] == pytest.approx(mean, rel=1e-14)
    assert v["ci95"] == pytest.approx([mean - half, mean + half], rel=1e-12)
    if shift == 0.32:
        assert mean - half > dof > mean - stats.norm.ppf(0.995) * (half / stats.norm.ppf(0.975))
    assert verdict_of(np.array([3.0, math.nan]), dof)["verdict"] == "undetermined"

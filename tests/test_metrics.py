"""The metrics on hand-computed cases, and the bands against scipy's chi2."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from beliefsim.metrics import chi2_band, ellipse_scale, nees, nis, rmse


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
    with pytest.raises(ValueError, match="positive dof"):
        chi2_band(0, 10)

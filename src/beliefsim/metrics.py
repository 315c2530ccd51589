"""Pure, vectorised metrics of estimation quality.

NEES  eps_k = e_k^T P_k^-1 e_k,  e_k = x_k - mu_k (heading wrapped)  ~ chi2(n)
NIS   eps_k = nu_k^T S_k^-1 nu_k (bearing wrapped)                      ~ chi2(m)
RMSE  sqrt(mean_k ||e_k||^2)
ANEES over N runs: (1/N) sum_i eps_i ~ chi2(N n) / N when the filter is consistent,
so its two-sided 95% band is [chi2.ppf(0.025, N n), chi2.ppf(0.975, N n)] / N.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


#: NEES/NIS are undefined where a pivot of P = L D L^T is not above this times max diag(P).
PIVOT_RTOL = 1e-12


def nees(err: Array, P: Array) -> Array:
    """e^T P^-1 e for stacks err (..., n), P (..., n, n); NaN where P is not positive definite.

    Computed from P = L D L^T (unit L, pivots D), the same code the batched engine
    runs, so a run record and a Monte Carlo batch agree on every value and on where
    it is undefined: where a pivot is not above PIVOT_RTOL times the largest
    diagonal entry of P (P_0 = 0, a rank-deficient first prior).
    """
    from beliefsim import entries as en

    err = np.asarray(err, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    n = err.shape[-1]
    flat_e = err.reshape(-1, n)
    flat_P = P.reshape(-1, n, n)
    if flat_e.shape[0] == 0:
        return np.full(err.shape[:-1], np.nan)
    e_entries: en.Vec = [np.ascontiguousarray(flat_e[:, i]) for i in range(n)]
    P_entries: en.Mat = [
        [np.ascontiguousarray(flat_P[:, i, j]) for j in range(n)] for i in range(n)
    ]
    with np.errstate(divide="ignore", invalid="ignore"):
        q, ok = en.ldl_quadratic(P_entries, e_entries, PIVOT_RTOL)
        out = np.where(ok, q, np.nan)
    result: Array = np.broadcast_to(out, flat_e.shape[:1]).reshape(err.shape[:-1]).copy()
    return result


def nis(nu: Array, S: Array) -> Array:
    """nu^T S^-1 nu for stacks nu (..., m), S (..., m, m): the NEES formula on innovations."""
    return nees(nu, S)


def rmse(err: Array, axis: int | tuple[int, ...] | None = 0) -> Array:
    """sqrt(mean(||e||^2)) of errors err (..., d) over ``axis`` (the last axis is summed)."""
    err = np.asarray(err, dtype=np.float64)
    sq = np.sum(err * err, axis=-1)
    out: Array = np.sqrt(np.mean(sq, axis=axis))
    return out


def chi2_quantile(q: float, dof: float) -> float:
    """The ``q`` quantile of chi2(dof): what scipy.stats.chi2.ppf(q, dof) computes, to
    the bit, from scipy.special (a fifth of scipy.stats' import time, paid by every
    command that draws a band)."""
    from scipy import special

    return float(2.0 * special.gammaincinv(0.5 * dof, q))


def chi2_band(dof: int, runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the mean of ``runs`` independent chi2(dof) values.

    [chi2.ppf((1-c)/2, runs dof), chi2.ppf((1+c)/2, runs dof)] / runs.
    """
    if dof <= 0 or runs <= 0:
        raise ValueError(f"chi2_band: expected positive dof and runs, got {dof}, {runs}")
    lo_q = (1.0 - confidence) / 2.0
    total = dof * runs
    return chi2_quantile(lo_q, total) / runs, chi2_quantile(1.0 - lo_q, total) / runs


def ellipse_scale(confidence: float = 0.95, dof: int = 2) -> float:
    """c = chi2.ppf(confidence, dof): the ellipse {p : p^T P^-1 p = c} holds ``confidence``.

    5.991 for 95% in 2D (SPEC, "Covariance ellipses"). In 2D the chi-square quantile
    has the closed form -2 ln(1 - confidence); other dimensions ask scipy.
    """
    if dof == 2:
        return -2.0 * math.log1p(-confidence)
    return chi2_quantile(confidence, dof)


def finite_or_none(x: float | np.floating[Any]) -> float | None:
    """``x`` as a float, or None when it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None


def fraction_inside(v: Array, lo: Array, hi: Array) -> float | None:
    """The fraction of the finite values of ``v`` inside [lo, hi] (None: none finite)."""
    ok = np.isfinite(v)
    if not ok.any():
        return None
    return float(np.mean((v[ok] >= lo[ok]) & (v[ok] <= hi[ok])))

"""Pure, vectorised metrics of estimation quality.

NEES  eps_k = e_k^T P_k^-1 e_k,  e_k = x_k - mu_k (heading wrapped)  ~ chi2(n)
NIS   eps_k = nu_k^T S_k^-1 nu_k (bearing wrapped)                      ~ chi2(m)
RMSE  sqrt(mean_k ||e_k||^2)
ANEES over N runs: (1/N) sum_i eps_i ~ chi2(N n) / N when the filter is consistent,
so its two-sided 95% band is [chi2.ppf(0.025, N n), chi2.ppf(0.975, N n)] / N.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import stats

Array = NDArray[np.float64]


def nees(err: Array, P: Array) -> Array:
    """e^T P^-1 e for stacks err (..., n), P (..., n, n); NaN where P is not positive definite."""
    err = np.asarray(err, dtype=np.float64)
    P = np.asarray(P, dtype=np.float64)
    out = np.full(err.shape[:-1], np.nan)
    flat_e = err.reshape(-1, err.shape[-1])
    flat_P = P.reshape(-1, P.shape[-1], P.shape[-1])
    flat_o = out.reshape(-1)
    if flat_e.shape[0] == 0:
        return out
    # Positive definite rows (by their smallest eigenvalue) go through one batched
    # Cholesky solve; the others (P = 0 at a known start, a rank-deficient prior) stay NaN.
    lam = np.linalg.eigvalsh(flat_P)
    scale = np.maximum(np.abs(lam).max(axis=-1), np.finfo(np.float64).tiny)
    ok = lam.min(axis=-1) > 1e-14 * scale
    if ok.any():
        idx = np.flatnonzero(ok)
        try:
            L = np.linalg.cholesky(flat_P[idx])
            y = np.linalg.solve(L, flat_e[idx][..., None])[..., 0]
            flat_o[idx] = np.einsum("...i,...i->...", y, y)
        except np.linalg.LinAlgError:
            for i in idx.tolist():
                try:
                    Li = np.linalg.cholesky(flat_P[i])
                except np.linalg.LinAlgError:
                    continue
                yi = np.linalg.solve(Li, flat_e[i])
                flat_o[i] = yi @ yi
    return out


def nis(nu: Array, S: Array) -> Array:
    """nu^T S^-1 nu for stacks nu (..., m), S (..., m, m): the NEES formula on innovations."""
    return nees(nu, S)


def rmse(err: Array, axis: int | tuple[int, ...] | None = 0) -> Array:
    """sqrt(mean(||e||^2)) of errors err (..., d) over ``axis`` (the last axis is summed)."""
    err = np.asarray(err, dtype=np.float64)
    sq = np.sum(err * err, axis=-1)
    out: Array = np.sqrt(np.mean(sq, axis=axis))
    return out


def chi2_band(dof: int, runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the mean of ``runs`` independent chi2(dof) values.

    [chi2.ppf((1-c)/2, runs dof), chi2.ppf((1+c)/2, runs dof)] / runs.
    """
    if dof <= 0 or runs <= 0:
        raise ValueError(f"chi2_band: expected positive dof and runs, got {dof}, {runs}")
    lo_q = (1.0 - confidence) / 2.0
    total = dof * runs
    return (
        float(stats.chi2.ppf(lo_q, total)) / runs,
        float(stats.chi2.ppf(1.0 - lo_q, total)) / runs,
    )


def ellipse_scale(confidence: float = 0.95, dof: int = 2) -> float:
    """c = chi2.ppf(confidence, dof): the ellipse {p : p^T P^-1 p = c} holds ``confidence``.

    5.991 for 95% in 2D (SPEC, "Covariance ellipses").
    """
    return float(stats.chi2.ppf(confidence, dof))

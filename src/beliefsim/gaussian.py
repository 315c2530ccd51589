"""Gaussian kernels shared by the filters: symmetrize, PSD checks, gain, Joseph update.

All matrices are float64 arrays; P is (n, n), H is (m, n), R and S are (m, m).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dposv

Array = NDArray[np.float64]


def symmetrize(P: Array) -> Array:
    """(P + P^T) / 2: removes the round-off asymmetry a product leaves behind."""
    return 0.5 * (P + P.swapaxes(-1, -2))


def symmetrize_inplace(P: Array) -> Array:
    """P <- (P + P^T) / 2 in place (P must be a fresh, writable array); returns P."""
    P += P.T  # numpy buffers the overlapping operand
    P *= 0.5
    return P


def is_symmetric(P: Array, rtol: float = 1e-9, atol: float = 1e-12) -> bool:
    """True when P equals its transpose to the given tolerances."""
    return bool(np.allclose(P, P.swapaxes(-1, -2), rtol=rtol, atol=atol))


def min_eigenvalue(P: Array) -> float:
    """The smallest eigenvalue of the symmetric part of P."""
    return float(np.linalg.eigvalsh(symmetrize(P)).min())


def is_psd(P: Array, tol: float = 1e-10) -> bool:
    """True when P is symmetric positive semidefinite.

    An eigenvalue counts as non-negative down to -tol * max(1, ||P||), the round-off
    a PSD matrix built from floating-point products can carry.
    """
    if not is_symmetric(P):
        return False
    scale = max(1.0, float(np.abs(P).max(initial=0.0)))
    return min_eigenvalue(P) >= -tol * scale


def psd_sqrt(P: Array) -> Array:
    """A matrix L with L L^T = P for a symmetric PSD P, singular P included.

    Built from the eigen-decomposition (P = V diag(l) V^T, L = V diag(sqrt(l))),
    with eigenvalues clipped at zero, so P = 0 gives L = 0 instead of the failure
    a Cholesky factorisation has there.
    """
    w, V = np.linalg.eigh(symmetrize(P))
    out: Array = V * np.sqrt(np.clip(w, 0.0, None))
    return out


@cache
def _eye(n: int) -> Array:
    eye = np.eye(n)
    eye.setflags(write=False)
    return eye


def kalman_gain(
    P: Array, H: Array, S: Array, nu: Array | None = None, HP: Array | None = None
) -> tuple[Array, float]:
    """K = P H^T S^-1 and NIS nu^T S^-1 nu, from one Cholesky solve (never an explicit inverse).

    LAPACK's dposv factors S = L L^T and solves S X = [H P | nu] in one call.
    Raises ``np.linalg.LinAlgError`` when S is not positive definite. The NIS is
    NaN when nu is None. ``HP``, when given, is H @ P already computed by the caller.
    """
    if HP is None:
        HP = H.dot(P)
    m = HP.shape[0]
    rhs = np.empty((m, HP.shape[1] + 1))
    rhs[:, :-1] = HP
    rhs[:, -1] = 0.0 if nu is None else nu
    _, X, info = dposv(S, rhs, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError("innovation covariance S is not positive definite")
    nis = math.nan if nu is None else float(rhs[:, -1].dot(X[:, -1]))
    return X[:, :-1].T, nis


def is_positive_definite(S: Array) -> bool:
    """True when the Cholesky factorisation of S succeeds (S symmetric PD)."""
    try:
        np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        return False
    return True


def joseph_update(P: Array, K: Array, H: Array, R: Array) -> Array:
    """The Joseph-form posterior, P+ = (I - K H) P (I - K H)^T + K R K^T, symmetrized.

    Unlike (I - K H) P it stays symmetric PSD for any gain K, which is what keeps
    P+ <= P- in the Loewner order under round-off (SPEC, "What the filters must satisfy").
    """
    I_KH = _eye(P.shape[0]) - K.dot(H)
    out: Array = I_KH.dot(P).dot(I_KH.T)
    out += K.dot(R).dot(K.T)
    sym: Array = out + out.T
    sym *= 0.5
    return sym


def ellipse_area(P2: Array, c: float) -> float:
    """Area of the ellipse {p : p^T P2^-1 p = c} for a 2x2 covariance: pi c sqrt(det P2)."""
    det = float(P2[0, 0] * P2[1, 1] - P2[0, 1] * P2[1, 0])
    return math.pi * c * math.sqrt(max(det, 0.0))


def noise_factor(S: Array) -> Array:
    """The factor L (L L^T = S) that turns standard normals into N(0, S) draws.

    The lower Cholesky factor when S is positive definite (for a diagonal S that
    is diag(sqrt(s_ii)), so component i of a draw comes from normal i), the
    eigen-decomposition square root when S is singular (S = 0 gives L = 0).
    """
    try:
        return np.asarray(np.linalg.cholesky(S), dtype=np.float64)
    except np.linalg.LinAlgError:
        return psd_sqrt(S)

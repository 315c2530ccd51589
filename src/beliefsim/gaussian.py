"""Gaussian helpers shared by the filters: symmetrize, PSD checks, square roots, ellipses.

(The Kalman update itself has one home: ``entries.kalman_update``.)

All matrices are float64 arrays; P is (n, n), H is (m, n), R and S are (m, m).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def symmetrize(P: Array) -> Array:
    """(P + P^T) / 2: removes the round-off asymmetry a product leaves behind."""
    return 0.5 * (P + P.swapaxes(-1, -2))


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
    """A matrix L with L L^T = P for a symmetric PSD P (n, n), or a stack (..., n, n),
    singular P included.

    Built from the eigen-decomposition (P = V diag(l) V^T, L = V diag(sqrt(l))),
    with eigenvalues clipped at zero, so P = 0 gives L = 0 instead of the failure
    a Cholesky factorisation has there.
    """
    w, V = np.linalg.eigh(symmetrize(P))
    out: Array = V * np.sqrt(np.clip(w, 0.0, None))[..., None, :]  # P (n, n) or a stack
    return out


def ellipse_area(P2: Array, c: float) -> float:
    """Area of the ellipse {p : p^T P2^-1 p = c} for a 2x2 covariance: pi c sqrt(det P2)."""
    s = float(max(abs(P2[0, 0]), abs(P2[1, 1]), abs(P2[0, 1]), abs(P2[1, 0])))
    if s < 1e150:  # det cannot overflow
        det = float(P2[0, 0] * P2[1, 1] - P2[0, 1] * P2[1, 0])
        return math.pi * c * math.sqrt(max(det, 0.0))
    if not s < math.inf:
        return math.nan
    a, b, c2, d = P2[0, 0] / s, P2[0, 1] / s, P2[1, 0] / s, P2[1, 1] / s  # scaled: no overflow
    return math.pi * c * s * math.sqrt(max(float(a * d - b * c2), 0.0))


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


def cholesky_where(S: Array) -> tuple[Array, NDArray[np.bool_]]:
    """Each lower Cholesky factor of a stack S (N, m, m), and ``ok`` (N,): where S[i] is
    not positive definite its factor is the identity (so solves stay finite) and ok is
    False, for the caller to keep the prior there."""
    N = len(S)
    ok = np.ones(N, dtype=bool)
    try:
        whole = np.asarray(np.linalg.cholesky(S), dtype=np.float64)
        return whole, ok
    except np.linalg.LinAlgError:  # some S is not positive definite: factor one by one
        L = np.empty_like(S)
        for i in range(N):
            try:
                L[i] = np.linalg.cholesky(S[i])
            except np.linalg.LinAlgError:
                ok[i] = False
                L[i] = np.eye(S.shape[-1])
        return L, ok

"""Gaussian kernels shared by the filters: symmetrize, PSD checks, gain, Joseph update.

All matrices are float64 arrays; P is (n, n), H is (m, n), R and S are (m, m).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
from numpy.typing import NDArray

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
    """A matrix L with L L^T = P for a symmetric PSD P (n, n), or a stack (..., n, n),
    singular P included.

    Built from the eigen-decomposition (P = V diag(l) V^T, L = V diag(sqrt(l))),
    with eigenvalues clipped at zero, so P = 0 gives L = 0 instead of the failure
    a Cholesky factorisation has there.
    """
    w, V = np.linalg.eigh(symmetrize(P))
    out: Array = V * np.sqrt(np.clip(w, 0.0, None))[..., None, :]  # P (n, n) or a stack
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

    S = L L^T is factored and S X = [H P | nu] solved by forward and back
    substitution, in Python floats: for the m <= 3 of a robot's sensors that is
    cheaper than any LAPACK call from Python (and keeps scipy.linalg, slow to
    import, off the one-run path). Raises ``np.linalg.LinAlgError`` when S is not
    positive definite. The NIS is NaN when nu is None. ``HP``, when given, is
    H @ P already computed by the caller.
    """
    if HP is None:
        HP = H.dot(P)
    Sl = S.tolist()
    m = len(Sl)
    if m == 2:  # the seed's sensors: the same substitution, written out
        return _gain2(Sl, HP.tolist(), None if nu is None else nu.tolist())
    L = [[0.0] * m for _ in range(m)]
    for j in range(m):
        d = Sl[j][j] - sum(L[j][k] * L[j][k] for k in range(j))
        if not d > 0.0:
            raise np.linalg.LinAlgError("innovation covariance S is not positive definite")
        ljj = math.sqrt(d)
        L[j][j] = ljj
        for i in range(j + 1, m):
            L[i][j] = (Sl[i][j] - sum(L[i][k] * L[j][k] for k in range(j))) / ljj
    cols = [list(c) for c in zip(*HP.tolist(), strict=True)]  # the columns of H P
    if nu is not None:
        cols.append(nu.tolist())
    out = []
    for b in cols:  # S x = b: L y = b, then L^T x = y
        y = [0.0] * m
        for i in range(m):
            y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
        x = [0.0] * m
        for i in reversed(range(m)):
            x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, m))) / L[i][i]
        out.append(x)
    nis = math.nan
    if nu is not None:
        xn = out.pop()
        nis = sum(a * b for a, b in zip(cols[-1], xn, strict=True))
    return np.array(out), nis


def _gain2(
    S: list[list[float]], HP: list[list[float]], nu: list[float] | None
) -> tuple[Array, float]:
    a, b = S[0]
    c = S[1][1]
    if not a > 0.0:
        raise np.linalg.LinAlgError("innovation covariance S is not positive definite")
    l00 = math.sqrt(a)
    l10 = b / l00
    d = c - l10 * l10
    if not d > 0.0:
        raise np.linalg.LinAlgError("innovation covariance S is not positive definite")
    l11 = math.sqrt(d)
    rows = []
    for b0, b1 in zip(HP[0], HP[1], strict=True):
        y0 = b0 / l00
        x1 = (b1 - l10 * y0) / l11 / l11
        rows.append(((y0 - l10 * x1) / l00, x1))
    nis = math.nan
    if nu is not None:
        y0 = nu[0] / l00
        y1 = (nu[1] - l10 * y0) / l11
        nis = y0 * y0 + y1 * y1
    return np.array(rows), nis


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

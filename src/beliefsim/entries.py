"""Matrices of a batch, one array per entry: the algebra of the batched engine.

A batch of N small matrices is held as nested lists ``M[i][j]``, each entry
either an (N,) float64 array (it differs between runs) or a Python float (the
same in every run: a Jacobian's constant 0, 1 or -1, a noise covariance, or a
whole covariance that does not depend on the data, as in a linear
time-invariant model). Every operation is a handful of whole-batch vector
operations, never a small-matrix numpy call per run, and:

- products with a constant 0 vanish and products with a constant 1 are free,
  so the sparsity of a Jacobian costs nothing;
- float-only inputs give float outputs: a covariance that does not depend on
  the data is computed once for the whole batch, automatically.

Symmetric results compute the upper triangle and share each entry with its
mirror (the same object), so they are exactly symmetric.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
#: One entry of a batch of matrices: the same float in every run, or one value per run.
Entry = float | Array
Vec = list[Entry]
Mat = list[list[Entry]]


def cos(a: Any) -> Any:
    """cos of an entry: libm's on a float (one run), numpy's on an array (a batch). A
    float gives a numpy scalar, so what follows divides as numpy does (inf, not an
    exception, at a zero: a robot on its landmark, masked by the singularity check)."""
    return np.float64(math.cos(a)) if isinstance(a, float) else np.cos(a)


def sin(a: Any) -> Any:
    """sin of an entry (as ``cos``)."""
    return np.float64(math.sin(a)) if isinstance(a, float) else np.sin(a)


def is_const(a: Entry, value: float) -> bool:
    """True when ``a`` is the Python float ``value`` (a structural constant)."""
    return isinstance(a, float) and a == value


def mul(a: Entry, b: Entry) -> Entry:
    """a * b, free when either is the constant 0 or 1."""
    if isinstance(a, float):
        if a == 0.0:
            return 0.0
        if a == 1.0:
            return b
    if isinstance(b, float):
        if b == 0.0:
            return 0.0
        if b == 1.0:
            return a
    return a * b


def add(a: Entry, b: Entry) -> Entry:
    """a + b, free when either is the constant 0."""
    if is_const(a, 0.0):
        return b
    if is_const(b, 0.0):
        return a
    return a + b


def sub(a: Entry, b: Entry) -> Entry:
    """a - b, free when b is the constant 0."""
    if is_const(b, 0.0):
        return a
    if is_const(a, 0.0):
        return -b
    return a - b


def dot(a: Sequence[Entry], b: Sequence[Entry]) -> Entry:
    """sum_k a_k b_k, left to right.

    Where the terms are floats (one run, or constants of a batch) it does inline what
    ``add(acc, mul(x, y))`` does, with the same results to the bit: one run's update
    runs entry-wise through this loop, and the calls cost more than the arithmetic.
    """
    acc: Entry = 0.0
    for x, y in zip(a, b, strict=True):
        if isinstance(x, float) and isinstance(y, float) and isinstance(acc, float):
            if x == 0.0 or y == 0.0:
                continue  # mul gives the constant 0, which add skips
            p = x * y  # x or y 1.0: the other, exactly, as mul returns it
            if p != 0.0:
                acc = p if acc == 0.0 else acc + p
        else:
            acc = add(acc, mul(x, y))
    return acc


def sqrt(a: Entry) -> Entry:
    return math.sqrt(a) if isinstance(a, float) else np.sqrt(a)  # np.float64 is a float


def matvec(A: Mat, x: Sequence[Entry]) -> Vec:
    """A x."""
    return [dot(row, x) for row in A]


def transpose(A: Mat) -> Mat:
    return [list(col) for col in zip(*A, strict=True)]


def matmul(A: Mat, B: Mat) -> Mat:
    """A B."""
    Bt = transpose(B)
    return [[dot(row, col) for col in Bt] for row in A]


def congruence(A: Mat, P: Mat) -> Mat:
    """A P A^T for a symmetric P, exactly symmetric (upper triangle, mirrored)."""
    AP = matmul(A, P)
    n = len(A)
    out: Mat = [[0.0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            out[i][j] = out[j][i] = dot(AP[i], A[j])
    return out


def madd(A: Mat, B: Mat) -> Mat:
    """A + B entrywise (sharing mirrored entries keeps a symmetric sum symmetric)."""
    n = len(A)
    out: Mat = [[0.0] * len(A[0]) for _ in range(n)]
    for i in range(n):
        for j in range(len(A[0])):
            if j < i and len(A) == len(A[0]) and A[i][j] is A[j][i] and B[i][j] is B[j][i]:
                out[i][j] = out[j][i]
            else:
                out[i][j] = add(A[i][j], B[i][j])
    return out


def const_mat(M: Array | Sequence[Sequence[float]]) -> Mat:
    """A matrix that is the same in every run, as float entries."""
    return [[float(v) for v in row] for row in np.asarray(M, dtype=np.float64)]


def identity(n: int) -> Mat:
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


#: A mask: a Python/numpy bool when the same for every run, else an (N,) bool array.
Mask = bool | np.bool_ | NDArray[np.bool_]


def select(cond: Mask, a: Entry, b: Entry) -> Entry:
    """a where cond, else b (no array is built when cond is one bool)."""
    if isinstance(cond, bool | np.bool_):
        return a if cond else b
    return np.where(cond, a, b)


def both(a: Mask, b: Mask) -> Mask:
    if isinstance(a, bool | np.bool_) and a:
        return b
    return np.logical_and(a, b)


def cholesky(S: Mat) -> tuple[Mat, Mask]:
    """Lower L with L L^T = S, and ``ok``: True where S is positive definite.

    Where a pivot is not positive its square root is taken of 1 instead (so
    nothing is NaN) and ok is False there; callers keep the prior where not ok.
    """
    m = len(S)
    L: Mat = [[0.0] * m for _ in range(m)]
    ok: Mask = True
    for j in range(m):
        d = sub(S[j][j], dot(L[j][:j], L[j][:j]))
        good = d > 0.0
        ok = both(ok, good)
        Ljj = sqrt(select(good, d, 1.0))
        L[j][j] = Ljj
        for i in range(j + 1, m):
            L[i][j] = sub(S[i][j], dot(L[i][:j], L[j][:j])) / Ljj
    return L, ok


def forward(L: Mat, b: Sequence[Entry]) -> Vec:
    """y with L y = b (L lower triangular)."""
    y: Vec = []
    for i, bi in enumerate(b):
        y.append(sub(bi, dot(L[i][:i], y)) / L[i][i])
    return y


def backward(L: Mat, y: Sequence[Entry]) -> Vec:
    """x with L^T x = y (L lower triangular)."""
    m = len(y)
    x: Vec = [0.0] * m
    for i in reversed(range(m)):
        acc = y[i]
        for k in range(i + 1, m):
            acc = sub(acc, mul(L[k][i], x[k]))
        x[i] = acc / L[i][i]
    return x


def kalman_update(
    mean: Sequence[Entry],
    P: Mat,
    nu: Sequence[Entry],
    H: Mat,
    R: Mat,
    usable: Mask,
    angular: Sequence[bool],
    wrap: Any,
    keep: dict[str, Any] | None = None,
) -> tuple[Vec, Mat, Entry, Mask]:
    """The Kalman update of the SPEC, entry-wise: S = H P H^T + R, its Cholesky factor,
    the gain K = P H^T S^-1 by forward and backward solves, NIS = |L^-1 nu|^2,
    mu+ = mu + K nu (``wrap`` applied to the ``angular`` components) and the Joseph
    form P+ = (I - K H) P (I - K H)^T + K R K^T.

    ``nu`` is the innovation (already wrapped), ``usable`` where the model could be
    linearised. Returns the posterior (the prior kept where the update is skipped: not
    usable, or S not positive definite), the NIS and that mask ``ok``; ``keep``, when
    given, receives the innovation covariance ``S`` and the gain ``K``. This is the
    one home of the Kalman update: the one-run KF/EKF run it on floats, the numpy
    batch on arrays, and the compiled kernels inline its straight-line form,
    generated from it (``engine._trace``).
    """
    n = len(mean)
    m = len(nu)
    PHt = matmul(P, transpose(H))  # (n, m)
    Sm: Mat = [[0.0] * m for _ in range(m)]
    for a in range(m):
        for b in range(a, m):
            Sm[a][b] = Sm[b][a] = add(dot(H[a], [PHt[r][b] for r in range(n)]), R[a][b])
    L, ok = cholesky(Sm)
    ok = both(ok, usable)
    K = [backward(L, forward(L, PHt[r])) for r in range(n)]  # K[r][j]
    if keep is not None:
        keep["S"], keep["K"] = Sm, K
    y = forward(L, nu)
    nis = dot(y, y)
    new_mean = [add(mean[r], dot(K[r], nu)) for r in range(n)]
    new_mean = [wrap(v) if a else v for v, a in zip(new_mean, angular, strict=True)]
    A: Mat = [
        [sub(1.0 if r == c else 0.0, dot(K[r], [H[j][c] for j in range(m)])) for c in range(n)]
        for r in range(n)
    ]
    P_new = madd(congruence(A, P), congruence(K, R))
    if isinstance(ok, bool | np.bool_):
        if not ok:
            return list(mean), P, nis, ok
        return new_mean, P_new, nis, ok
    out_mean = [select(ok, a, b) for a, b in zip(new_mean, mean, strict=True)]
    out_P: Mat = [[0.0] * n for _ in range(n)]
    for a in range(n):
        for b in range(a, n):
            out_P[a][b] = out_P[b][a] = select(ok, P_new[a][b], P[a][b])
    return out_mean, out_P, nis, ok


_TINY = float(np.finfo(np.float64).tiny)


def ldl3(
    p00: Any, p01: Any, p02: Any, p11: Any, p12: Any, p22: Any,
    e0: Any, e1: Any, e2: Any, rtol: Any,
) -> tuple[Any, Any]:  # fmt: skip
    """The n = 3 NEES e^T P^-1 e by P = L D L^T, written once, straight-line: on arrays
    (the numpy batch), and traced into the compiled lanes' form (``engine/_forms.ldl3_form``,
    generated from this function by ``engine._trace``). Returns (q, ok), ok where every
    pivot is above rtol times the largest diagonal entry."""
    floor = np.maximum(np.maximum(np.maximum(p00, p11), p22), _TINY) * rtol
    g0 = p00 > floor
    d0 = np.where(g0, p00, 1.0)
    l10 = p01 / d0
    l20 = p02 / d0
    d1 = p11 - (l10 * l10) * d0
    g1 = d1 > floor
    d1 = np.where(g1, d1, 1.0)
    l21 = (p12 - (l20 * l10) * d0) / d1
    d2 = p22 - (l20 * l20) * d0 - (l21 * l21) * d1
    g2 = d2 > floor
    d2 = np.where(g2, d2, 1.0)
    y0 = e0
    y1 = e1 - l10 * y0
    y2 = e2 - (l20 * y0 + l21 * y1)
    return (y0 * y0) / d0 + (y1 * y1) / d1 + (y2 * y2) / d2, g0 & g1 & g2


def _ldl_quadratic3(P: Mat, e: Sequence[Entry], rtol: float) -> tuple[Entry, Mask]:
    """ldl_quadratic for n = 3 and a P that differs between runs: ldl3 on arrays
    (the same operations as the generic loop, so the same bits, without its dispatch on
    every entry: a quarter of its time at a few thousand runs)."""
    e0, e1, e2 = e
    q, ok = ldl3(P[0][0], P[0][1], P[0][2], P[1][1], P[1][2], P[2][2], e0, e1, e2, rtol)
    return q, ok


def ldl_quadratic(P: Mat, e: Sequence[Entry], rtol: float) -> tuple[Entry, Mask]:
    """e^T P^-1 e from P = L D L^T (unit L), and ``ok``: P positive definite.

    ok is False where a pivot d_j is not above ``rtol`` times the largest
    diagonal entry of P: a singular or numerically rank-deficient P, where the
    quadratic form is not defined (its value there is meaningless, to be masked).
    """
    if len(P) == 3 and all(isinstance(P[i][j], np.ndarray) for i in range(3) for j in range(i, 3)):
        return _ldl_quadratic3(P, e, rtol)
    return _ldl_quadratic_loop(P, e, rtol)


def _ldl_quadratic_loop(P: Mat, e: Sequence[Entry], rtol: float) -> tuple[Entry, Mask]:
    """ldl_quadratic for any n and any mix of float and array entries."""
    n = len(P)
    scale: Entry = P[0][0]
    for i in range(1, n):
        scale = np.maximum(scale, P[i][i])
    floor = np.maximum(scale, np.finfo(np.float64).tiny) * rtol
    Lu: Mat = [[0.0] * n for _ in range(n)]
    d: Vec = []
    ok: Mask = True
    for j in range(n):
        dj: Entry = P[j][j]
        for k in range(j):
            dj = sub(dj, mul(mul(Lu[j][k], Lu[j][k]), d[k]))
        good = dj > floor
        ok = both(ok, good)
        dj = select(good, dj, 1.0)
        d.append(dj)
        for i in range(j + 1, n):
            acc = P[i][j]
            for k in range(j):
                acc = sub(acc, mul(mul(Lu[i][k], Lu[j][k]), d[k]))
            Lu[i][j] = acc / dj
    y: Vec = []
    q: Entry = 0.0
    for i in range(n):
        yi = sub(e[i], dot(Lu[i][:i], y))
        y.append(yi)
        q = add(q, mul(yi, yi) / d[i])
    return q, ok

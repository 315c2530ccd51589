"""Which landmark is each measurement of a report? (SPEC, "Build the map"; decision 0022)

The associators work on the Gaussian belief of the state and the report's M
measurements against C candidate landmarks:

- ``individual``: each pair's squared Mahalanobis distance d2[i, c] = nu' S^-1 nu
  (nu the innovation of measurement i against candidate c, S = H P H^T + R);
- ``nearest``: gated nearest neighbour, one measurement per landmark per report: the
  pairs within the gate in order of their distance, each taken if neither its
  measurement nor its landmark is taken yet;
- ``jcbb``: joint compatibility branch and bound (Neira and Tardos 2001): the
  hypothesis (a landmark or none for each measurement, no landmark twice) with the most
  pairs whose joint innovation passes the chi-square gate of its dimension, ties broken
  by the smaller joint distance. Its search visits only individually compatible pairs
  and prunes a branch that cannot beat the best hypothesis found (the joint distance
  of a hypothesis never falls when a pair is added: a Schur complement is PSD).

Both return, per measurement, the candidate's index or -1 (none). ``Joint`` computes
the joint distance of a hypothesis from the candidates' innovations and Jacobians over
the state's columns they touch, so the same search serves a known map (the robot's
columns) and SLAM (the robot's and each landmark's).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim.metrics import chi2_quantile

Array = NDArray[np.float64]
Ints = NDArray[np.int64]

#: ``association``'s searches by name
ASSOCIATORS = ("nearest", "jcbb")


def individual(nu: Array, S: Array) -> Array:
    """d2 (M, C): nu (M, C, m) the innovations, S (C, m, m) each candidate's innovation
    covariance (positive definite)."""
    L = np.linalg.cholesky(S)  # (C, m, m)
    y = np.linalg.solve(L[None], nu[..., None])[..., 0]  # (M, C, m)
    out: Array = np.sum(y * y, axis=-1)
    return out


def nearest(d2: Array, bound: float) -> Ints:
    """Gated nearest neighbour: each measurement's candidate or -1, one measurement per
    candidate, pairs taken in order of their distance (ties: measurement, then
    candidate order)."""
    M, C = d2.shape
    out = np.full(M, -1, dtype=np.int64)
    if M == 0 or C == 0:
        return out
    i, c = np.nonzero(d2 <= bound)
    order = np.lexsort((c, i, d2[i, c]))
    taken = np.zeros(C, dtype=bool)
    for a, b in zip(i[order].tolist(), c[order].tolist(), strict=True):
        if out[a] < 0 and not taken[b]:
            out[a] = b
            taken[b] = True
    return out


def ambiguous(pick: Ints, d2: Array, bound: float) -> NDArray[np.bool_]:
    """Which measurements' pairs are not sure (M,): its measurement fits another
    candidate within the gate too, or its candidate another measurement (a first
    sighting beside a known landmark, clutter beside one). Unpaired: False."""
    fits = d2 <= bound
    out = np.zeros(len(pick), dtype=bool)
    for i, c in enumerate(pick.tolist()):
        if c >= 0:
            out[i] = fits[i].sum() > 1 or fits[:, c].sum() > 1
    return out


@dataclass(frozen=True, eq=False)
class Joint:
    """The joint distance of a hypothesis: per candidate c its predicted innovations
    nu (M, C, m), its Jacobian H[c] (m, len(cols[c])) over the state's columns cols[c],
    the state's covariance P (n, n) and the measurement noise R (m, m)."""

    nu: Array
    H: Sequence[Array]
    cols: Sequence[NDArray[np.intp]]
    P: Array
    R: Array

    def __call__(self, pairs: Sequence[tuple[int, int]]) -> float:
        """D2 = nu' S^-1 nu of the stacked innovations of ``pairs`` (measurement,
        candidate), S = H P H^T + blockdiag(R)."""
        if not pairs:
            return 0.0
        used = np.unique(np.concatenate([self.cols[c] for _, c in pairs]))
        m = self.R.shape[0]
        H = np.zeros((m * len(pairs), len(used)))
        for row, (_, c) in enumerate(pairs):
            H[row * m : (row + 1) * m, np.searchsorted(used, self.cols[c])] = self.H[c]
        S = H @ self.P[np.ix_(used, used)] @ H.T + np.kron(np.eye(len(pairs)), self.R)
        nu = np.concatenate([self.nu[i, c] for i, c in pairs])
        try:
            y = np.linalg.solve(np.linalg.cholesky(0.5 * (S + S.T)), nu)
        except np.linalg.LinAlgError:
            return float("inf")
        return float(y @ y)


def jcbb(
    d2: Array, gate: float, m: int, joint: Callable[[Sequence[tuple[int, int]]], float]
) -> Ints:
    """Joint compatibility branch and bound: each measurement's candidate or -1. ``d2``
    (M, C) the individual distances (a pair is tried only within the individual gate of
    probability ``gate``), ``joint`` a hypothesis' joint distance, compatible when at most
    the chi-square quantile of ``gate`` on m times its pairs degrees of freedom."""
    M = d2.shape[0]
    bound1 = chi2_quantile(gate, m)
    options = [[int(c) for c in np.argsort(d2[i], kind="stable") if d2[i, c] <= bound1]
               for i in range(M)]  # fmt: skip
    best: list[tuple[int, int]] = []
    best_d2 = float("inf")
    limits: dict[int, float] = {}

    def limit(pairs: int) -> float:
        if pairs not in limits:
            limits[pairs] = chi2_quantile(gate, m * pairs)
        return limits[pairs]

    def search(i: int, pairs: list[tuple[int, int]], used: set[int], dist: float) -> None:
        nonlocal best, best_d2
        if i == M:
            if len(pairs) > len(best) or (len(pairs) == len(best) and dist < best_d2):
                best, best_d2 = list(pairs), dist
            return
        can = len(pairs) + (M - i)  # the most pairs this branch can reach
        if can < len(best) or (can == len(best) and dist >= best_d2):
            return
        for c in options[i]:
            if c in used:
                continue
            pairs.append((i, c))
            dist2 = joint(pairs)
            if dist2 <= limit(len(pairs)):
                used.add(c)
                search(i + 1, pairs, used, dist2)
                used.discard(c)
            pairs.pop()
        # measurement i paired with nothing: worth it only if the rest can still win
        if len(pairs) + (M - i - 1) > len(best) or (
            len(pairs) + (M - i - 1) == len(best) and dist < best_d2
        ):
            search(i + 1, pairs, used, dist)

    search(0, [], set(), 0.0)
    out = np.full(M, -1, dtype=np.int64)
    for i, c in best:
        out[i] = c
    return out

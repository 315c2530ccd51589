"""The NEES of a SLAM run's whole state (robot and placed landmarks) at each row, for
the record's ``nees_map``: the run keeps each row's mean and covariance, and the NEES is
formed at the end, when it is known which true landmark each placed one stands for.

The kept states are bounded: every row while they fit ``BUDGET`` bytes, then every 2nd,
4th, ... row (``nees_map`` NaN between), so a map of hundreds of landmarks does not keep
gigabytes (a state of n entries costs 8 n^2 bytes a row).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from beliefsim.filters import slam

Array = np.ndarray

#: The bytes of whole states a run keeps for nees_map
BUDGET = 256 * 2**20


class WholeStates:
    """Each kept row's whole state (mean, covariance), by row."""

    def __init__(self) -> None:
        self.rows: dict[int, tuple[Array, Array]] = {}
        self.seen = 0
        self.stride = 1
        self.bytes = 0

    def keep(self, mean: Array, cov: Array) -> None:
        e = self.seen
        self.seen += 1
        if e % self.stride:
            return
        self.rows[e] = (mean, cov)
        self.bytes += mean.nbytes + cov.nbytes
        while self.bytes > BUDGET and len(self.rows) > 1:
            self.stride *= 2
            self.rows = {i: v for i, v in self.rows.items() if i % self.stride == 0}
            self.bytes = sum(m.nbytes + c.nbytes for m, c in self.rows.values())

    def nees_map(
        self, E: int, layout: slam.MapLayout, motion: Any, created: Any, truth: Array,
        truth_map: Array | None, L: int,
    ) -> Array:  # fmt: skip
        """The NEES at each of the E rows (NaN where the truth is unknown or the row was
        not kept), over the robot and the placed landmarks the truth has (with an unknown
        association: those matched to one); ``created`` is each slot's placing row. The
        rows between two placements share a layout, so each such span is one stack."""
        out = np.full(E, math.nan)
        if truth_map is None or not self.rows:
            return out
        lay = slam.MapLayout(layout.r, L, layout.angular)
        rows = np.array(sorted(self.rows), dtype=np.intp)
        n = len(rows)
        mean = np.zeros((n, lay.n))
        cov = np.zeros((n, lay.n, lay.n))
        for i, e in enumerate(rows.tolist()):
            m, c = self.rows[e]
            a = min(lay.n, len(m))
            mean[i, :a], cov[i, :a, :a] = m[:a], c[:a, :a]
        known = np.isfinite(truth_map[:, 0])
        truth_map = np.where(known[:, None], truth_map, 0.0)
        err = np.empty_like(mean)
        err[:, : lay.r] = motion.residual(truth[rows], mean[:, : lay.r])
        # truth - estimate, as the robot's error
        err[:, lay.r :] = (truth_map[None] - mean[:, lay.r :].reshape(n, -1, 2)).reshape(n, -1)
        starts = sorted({0, *(int(c) for c in created if c >= 0)})
        for a, b in zip(starts, [*starts[1:], E], strict=True):
            placed = (created >= 0) & (created <= a) & known
            sel = (rows >= a) & (rows < b)
            if sel.any():
                out[rows[sel]] = slam.map_nees(lay, err[sel], cov[sel], placed)
        return out

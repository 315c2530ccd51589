"""Where the lane kernels' noise comes from: draws made beforehand (mode 0) or drawn in
the kernel from each lane's own streams (mode 1, numpy's generator compiled, _rng).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from beliefsim.engine._rng import lanes_fill, lanes_seed


@nb.njit(cache=True)
def noise_start(src, r0, B, n, nw, m):  # type: ignore[no-untyped-def]
    """A block's noise buffers (E0 (n, B), W (nw, B), Z (m, B)) and stream states
    (STW, STZ (4, B), mode 1), with the initial-state normals of lanes r0.. in E0."""
    E0 = np.empty((n, B))
    W = np.empty((1, nw, B))
    Z = np.empty((1, m, B))
    STW = np.empty((4, B), dtype=np.uint64)
    STZ = np.empty((4, B), dtype=np.uint64)
    if src[0] == 0:
        e0 = src[1]
        for i in range(E0.shape[0]):
            for b in range(B):
                E0[i, b] = e0[i, r0 + b]
    else:
        ste = np.empty((4, B), dtype=np.uint64)
        lanes_seed(src[4], r0, B, ste)
        lanes_fill(ste, E0, B, src[7], src[8], src[9], src[10], src[11])
        lanes_seed(src[5], r0, B, STW)
        lanes_seed(src[6], r0, B, STZ)
    return E0, W, Z, STW, STZ


@nb.njit(cache=True)
def _noise_rows(src, drawn, t, r0, B, BUF, ST):  # type: ignore[no-untyped-def]
    """Where time index t of the lanes' noise is: (array, t, first run) to read it as
    array[t, j, first + b]. Mode 0: the drawn array itself (no copy); mode 1: BUF
    (1, c, B), filled from the lane streams ST."""
    if src[0] == 0:
        return drawn, t, r0
    lanes_fill(ST, BUF[0], B, src[7], src[8], src[9], src[10], src[11])
    return BUF, 0, 0


@nb.njit(cache=True)
def noise_step(src, k, r0, B, W, STW):  # type: ignore[no-untyped-def]
    """Step k's process normals of the lanes: (array, t, first run), see _noise_rows."""
    return _noise_rows(src, src[2], k - 1, r0, B, W, STW)


@nb.njit(cache=True)
def noise_update(src, u, r0, B, Z, STZ):  # type: ignore[no-untyped-def]
    """Update u's measurement normals of the lanes: (array, t, first run)."""
    return _noise_rows(src, src[3], u, r0, B, Z, STZ)

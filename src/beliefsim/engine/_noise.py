"""Where the lane kernels' noise comes from (``_structs.Noise``): draws made beforehand, or
drawn in the kernel from each lane's own streams (``own``: numpy's generator compiled, _rng).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from beliefsim.engine._rng import lanes_fill, lanes_seed


@nb.njit(cache=True)
def noise_start(src, r0, B, n, nw, m):  # type: ignore[no-untyped-def]
    """A block's noise buffers (E0 (n, B), W (nw, B), Z (m, B)) and stream states
    (STW, STZ (4, B), when the lanes draw their own), with the initial-state normals
    of lanes r0.. in E0."""
    E0 = np.empty((n, B))
    W = np.empty((1, nw, B))
    Z = np.empty((1, m, B))
    STW = np.empty((4, B), dtype=np.uint64)
    STZ = np.empty((4, B), dtype=np.uint64)
    if not src.own:
        e0 = src.e0
        for i in range(E0.shape[0]):
            for b in range(B):
                E0[i, b] = e0[i, r0 + b]
    else:
        ste = np.empty((4, B), dtype=np.uint64)
        lanes_seed(src.initial, r0, B, ste)
        lanes_fill(ste, E0, B, src.ki, src.wi, src.fi, src.r_tail, src.inv_r)
        lanes_seed(src.process, r0, B, STW)
        lanes_seed(src.sensor, r0, B, STZ)
    return E0, W, Z, STW, STZ


@nb.njit(cache=True)
def _noise_rows(src, drawn, t, r0, B, BUF, ST):  # type: ignore[no-untyped-def]
    """Where time index t of the lanes' noise is: (array, t, first run) to read it as
    array[t, j, first + b]. Drawn beforehand: the array itself (no copy); own: BUF
    (1, c, B), filled from the lane streams ST."""
    if not src.own:
        return drawn, t, r0
    lanes_fill(ST, BUF[0], B, src.ki, src.wi, src.fi, src.r_tail, src.inv_r)
    return BUF, 0, 0


@nb.njit(cache=True)
def noise_step(src, k, r0, B, W, STW):  # type: ignore[no-untyped-def]
    """Step k's process normals of the lanes: (array, t, first run), see _noise_rows."""
    return _noise_rows(src, src.w, k - 1, r0, B, W, STW)


@nb.njit(cache=True)
def noise_update(src, u, r0, B, Z, STZ):  # type: ignore[no-untyped-def]
    """Update u's measurement normals of the lanes: (array, t, first run)."""
    return _noise_rows(src, src.z, u, r0, B, Z, STZ)

"""The named arguments of the compiled lane kernels (numba takes named tuples), instead of
positional lists and integer codes: what a kernel models, where its noise comes from,
and what it adds its statistics into."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Words = NDArray[np.uint64]


class Noise(NamedTuple):
    """Where the lanes' normals come from: ``own`` False, the draws made beforehand
    (e0 (n, N), w (K, nw, N), z (U, m, N)); True, each lane draws them itself from its
    streams' words (initial, process, sensor: (N, 4)) with numpy's ziggurat tables."""

    own: bool
    e0: Array
    w: Array
    z: Array
    initial: Words
    process: Words
    sensor: Words
    ki: Words
    wi: Array
    fi: Array
    r_tail: float
    inv_r: float


class Sums(NamedTuple):
    """What the kernels add into: per block and step (bsum (blocks, 3, K + 1): NEES,
    squared position and heading errors; bcnt: where NEES is defined), per block and
    update (bnis, bnis_cnt), per run (runs (6, N)); ``block`` runs per block."""

    bsum: Array
    bcnt: NDArray[np.int64]
    bnis: Array
    bnis_cnt: NDArray[np.int64]
    runs: Array
    block: int


class DiffDrive2(NamedTuple):
    """The differential drive with one 2-component sensor (range/bearing to
    ``landmark``, or linear with C), its EKF's noise model and initial belief."""

    range_bearing: bool
    every: int
    dt: float
    wheel: Array  # (K, 2): each step's (v, omega), of a schedule's inputs or the held ones
    Lw: Array  # the truth's process-noise factor
    Sw: Array  # the filter's process-noise covariance
    C: Array
    landmark: Array
    Lz: Array  # the truth's measurement-noise factor
    R: Array  # the filter's measurement-noise covariance
    x0: Array
    L0: Array
    P0: Array
    rtol: float  # the NEES pivot rule


class LTI(NamedTuple):
    """A linear time-invariant model with its data-independent KF quantities (gains
    Kg (U, n, m), S^-1 (U, m, m), P^-1 (K + 1, n, n), where NEES is defined); Bu
    (K, n) each step's B u."""

    every: int
    dt: float
    A: Array
    Bu: Array
    Lw: Array
    C: Array
    Lz: Array
    x0: Array
    L0: Array
    Kg: Array
    Sinv: Array
    Pinv: Array
    nees_ok: NDArray[np.bool_]

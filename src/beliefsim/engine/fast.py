"""The compiled path of the engine (numba, extra ``fast``): one fused kernel per run.

For the scenarios the kernel knows (a linear or differential-drive motion model,
one linear or range/bearing sensor, the KF/EKF of the SPEC) every run is a loop
over time in machine code, runs in parallel over the cores (``prange``): truth,
measurement, predict, Joseph update, NEES from P = L D L^T with the same pivot
rule, squared errors. Its inputs are the engine's own draws (``draw_chunk``), so
the truth is the one-run path's; it writes per-run, per-step arrays that the
numpy code turns into the same ChunkStats. The numpy path is the reference: a
test holds this one to it (1e-10). Compiled once and cached on disk.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.analysis.metrics import PIVOT_RTOL
from beliefsim.engine.batch import BLOCK, ChunkStats, Draws, Workspace
from beliefsim.gaussian import noise_factor
from beliefsim.scenarios.schema import Scenario
from beliefsim.sim.truth import schedule

Array = NDArray[np.float64]

_KERNEL: Any = None


def available() -> bool:
    """True when numba imports (the ``fast`` extra is installed)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def supports(scenario: Scenario) -> bool:
    """The kernel runs KF/EKF with linear or diff-drive motion and one sensor."""
    return (
        scenario.filter.type in ("kf", "ekf")
        and len(scenario.sensors) == 1
        and scenario.motion.type in ("linear", "diff_drive")
        and scenario.sensors[0].type in ("linear", "range_bearing")
        and len(scenario.sensors[0].measurement_names) <= 3
        and len(scenario.state_names) <= 3
    )


def _compile() -> Any:
    global _KERNEL
    if _KERNEL is None:
        from beliefsim.engine._kernel import kernel

        _KERNEL = kernel
    return _KERNEL


def filter_chunk_fast(
    scenario: Scenario,
    draws: Draws,
    seeds: NDArray[np.uint64],
    first_run: int = 0,
    work: Workspace | None = None,
) -> Any:
    """The ChunkStats of a chunk from the compiled kernel (truth simulated inside)."""
    kernel = _compile()
    sc = scenario
    K = sc.steps
    N = len(seeds)
    tm = sc.truth_motion()
    fm = sc.filter_motion()
    ts = sc.truth_sensors()[0]
    fs = sc.filter_sensors()[0]
    spec = sc.sensors[0]
    n = len(sc.state_names)
    m = len(spec.measurement_names)
    U = len(schedule(K, spec.every))
    motion_kind = 1 if sc.motion.type == "diff_drive" else 0
    sensor_kind = 1 if spec.type == "range_bearing" else 0
    if motion_kind == 1:
        wheel = np.array(tm.speeds(np.array(sc.control)), dtype=np.float64)  # type: ignore[attr-defined]
        A = np.eye(n)
        B = np.zeros((n, 2))
    else:
        wheel = np.zeros(2)
        A = np.asarray(tm.A, dtype=np.float64)  # type: ignore[attr-defined]
        B = np.asarray(tm.B, dtype=np.float64)  # type: ignore[attr-defined]
    if motion_kind == 0 and (
        not np.array_equal(tm.A, fm.A) or not np.array_equal(tm.B, fm.B)  # type: ignore[attr-defined]
    ):
        raise ValueError("fast path: the filter's A and B must be the truth's")
    Q = (
        np.asarray(fm.Q(np.zeros(n), np.zeros(2)), dtype=np.float64)
        if motion_kind == 0
        else np.zeros((n, n))
    )
    C = np.asarray(getattr(ts, "C", np.zeros((m, n))), dtype=np.float64)
    landmark = np.asarray(getattr(ts, "landmark", np.zeros(2)), dtype=np.float64)
    new = work.get if work is not None else (lambda _name, shape: np.empty(shape))
    nees = new("fast_nees", (N, K + 1))
    nis = new("fast_nis", (N, U))
    sqp = new("fast_sqp", (N, K + 1))
    sqh = new("fast_sqh", (N, K + 1))

    def f64(a: Any) -> Array:  # one signature: fresh, writable, C-contiguous float64
        return np.array(a, dtype=np.float64, order="C")

    kernel(
        motion_kind, sensor_kind, n, m, K, spec.every, float(sc.dt), f64(A), f64(B),
        f64(sc.control), f64(wheel),
        f64(noise_factor(tm.noise_cov)), f64(fm.noise_cov), f64(Q), f64(C), f64(landmark),
        f64(noise_factor(ts.noise_cov)), f64(fs.noise_cov),
        f64(sc.initial_state), f64(noise_factor(np.array(sc.initial_cov))),
        f64(sc.initial_cov), draws.e0, draws.w, draws.z[0], nees, nis, sqp, sqh, PIVOT_RTOL,
    )  # fmt: skip
    return _stats(seeds, first_run, K, motion_kind == 1, nees, nis, sqp, sqh)


def _stats(
    seeds: NDArray[np.uint64],
    first_run: int,
    K: int,
    heading: bool,
    nees: Array,
    nis: Array,
    sqp: Array,
    sqh: Array,
) -> ChunkStats:
    """stats_from_runs, with its reductions compiled (same definitions, NaN skipped)."""
    from beliefsim.engine._kernel import block_sums, row_sums

    nees_sum, nees_count = block_sums(nees, BLOCK)
    nis_sum, nis_count = block_sums(nis, BLOCK)
    sqp_sum, _ = block_sums(sqp, BLOCK)
    sqh_sum, _ = block_sums(sqh, BLOCK)
    rn, rc = row_sums(nees, 1)
    sn, sc_ = row_sums(nis, 0)
    pp, _ = row_sums(sqp, 1)
    hh, _ = row_sums(sqh, 1)
    N = len(seeds)
    with np.errstate(invalid="ignore", divide="ignore"):
        return ChunkStats(
            first_run=first_run,
            seeds=seeds,
            nees_sum=nees_sum,
            nees_count=nees_count,
            sq_pos_sum=sqp_sum,
            sq_head_sum=sqh_sum,
            nis_sum=nis_sum,
            nis_count=nis_count,
            run_mean_nees=np.where(rc > 0, rn / rc, math.nan),
            run_mean_nis=np.where(sc_ > 0, sn / sc_, math.nan),
            run_rmse_position=np.sqrt(pp / K),
            run_rmse_heading=np.sqrt(hh / K) if heading else np.full(N, math.nan),
            run_skipped=nis.shape[1] - sc_,
        )

"""The compiled path of the engine (numba, extra ``fast``): fused kernels.

For the scenarios the kernels know (a linear or differential-drive motion model,
one linear or range/bearing sensor, the KF/EKF of the SPEC) truth, measurement,
predict, Joseph update, NEES from P = L D L^T with the same pivot rule and the
squared errors run in machine code, blocks of runs in parallel over the cores
(``prange``). Where the lane kernels apply (q1's shape; differential drive with
a 2-component sensor) the runs of a 1024-run block are vector lanes and each lane
draws its own noise from its own streams with numpy's generator compiled
(engine._rng; ``fuses``), or reads draws made beforehand; other layouts run on the
numpy batch (``supports``). The draws are the one-run path's to the bit. The EKF
update is the numpy batch's own formula (``entries.kalman_update``), inlined as the
straight-line form ``engine._trace`` generates from it.
The kernels write per-block and per-run sums that become the same ChunkStats as
the numpy path's, which is the reference: tests hold this path to it (1e-10)
and to itself across chunkings (to the byte). Compiled once and cached on disk.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.engine import rules
from beliefsim.engine._structs import LTI, DiffDrive2, Noise, Sums
from beliefsim.engine.chunks import BLOCK, ChunkStats
from beliefsim.engine.draws import Draws, Workspace
from beliefsim.gaussian import noise_factor
from beliefsim.metrics import PIVOT_RTOL
from beliefsim.scenarios.kinds import kind_of, motion_kind_of
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import schedule

Array = NDArray[np.float64]


def available() -> bool:
    """True when numba imports (the ``fast`` extra is installed)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def supports(scenario: Scenario) -> bool:
    """The kernels run the KF/EKF with one sensor (inputs held or a schedule), in two layouts
    (``lanes``): linear motion with a linear sensor, or the differential drive with a
    2-component linear or range/bearing sensor. Everything else the numpy batch runs."""
    family = motion_kind_of(scenario.motion).lanes
    return (
        scenario.filter.type in ("kf", "ekf")
        and rules.lanes(scenario)
        and len(scenario.sensors) == 1
        and family is not None
        and family in kind_of(scenario.sensors[0]).lanes
        and not scenario.motion.per_step  # the kernels scale the noise by dt
        and len(scenario.sensors[0].measurement_names) <= 3
        and len(scenario.state_names) <= 3
        and lanes(scenario)
    )


def kernels(scenario: Scenario) -> list[Any]:
    """The compiled functions (numba dispatchers) the compiled path calls for this
    scenario (``supports`` it): its lane kernel, and the compiled draws where the kernel
    reads draws made beforehand."""
    from beliefsim.engine import _kernel_dd, _kernel_lti, _rng

    sc = scenario
    out: list[Any] = [_kernel_dd.kernel_dd_lanes]
    if is_lti(sc):
        q1_shape = (
            len(sc.state_names) == 2
            and len(sc.sensors[0].measurement_names) == 2
            and np.shape(sc.truth_motion().noise_cov) == (2, 2)
        )
        out = [_kernel_lti.kernel_lti2_lanes if q1_shape else _kernel_lti.kernel_lti_lanes]
    if not fuses(sc) and compiled_draws_ok():  # else numpy draws them: nothing compiled
        out.append(_rng.draw_time_major)
    return out


def build() -> list[tuple[str, float]]:
    """Compile the kernels of the presets' layouts into numba's cache (``beliefsim
    compile``): q1's (linear) and q2b's (differential drive), drawing their own noise
    and reading draws. Returns each kernel's name and the seconds it took (about a
    minute in all after an install, a second or two once cached)."""
    import time

    from beliefsim.engine.draws import draw_chunk
    from beliefsim.scenarios import load

    seeds = np.arange(2, dtype=np.uint64)
    out = []
    for name in ("q1", "q2b"):
        sc = load(name, ["steps=16"])
        t0 = time.perf_counter()
        if fuses(sc):
            run_chunk_fused(sc, seeds)
        draws = (
            draw_chunk_fast(sc, seeds)
            if compiled_draws_ok()
            else draw_chunk(sc, seeds, layout="time")
        )
        filter_chunk_fast(sc, draws, seeds)
        out.append((", ".join(k.__name__ for k in kernels(sc)), time.perf_counter() - t0))
    return out


def built_by_compile(scenario: Scenario) -> bool:
    """True when ``beliefsim compile`` builds every kernel this scenario calls (the
    presets' layouts; a linear model of another shape compiles on its first use)."""
    names = {"kernel_lti2_lanes", "kernel_dd_lanes", "draw_time_major"}
    return supports(scenario) and {k.__name__ for k in kernels(scenario)} <= names


def compiled(scenario: Scenario) -> bool:
    """True when every kernel this scenario's compiled path calls is in numba's cache on
    disk, valid for its source (a first call then loads it in a second or two instead
    of compiling for about a minute: ``beliefsim compile`` builds them). Read from
    numba's cache index; any doubt (another numba's internals) counts as not compiled,
    which only means the numpy path runs."""
    if not (available() and supports(scenario)):
        return False
    try:
        return all(bool(k._cache._cache_file._load_index()) for k in kernels(scenario))
    except Exception:
        return False


def is_lti(scenario: Scenario) -> bool:
    """A linear motion model and linear sensors: the covariance does not depend on the data."""
    return motion_kind_of(scenario.motion).lanes == "lti" and all(
        "lti" in kind_of(s).lanes for s in scenario.sensors
    )


def lti_sequence(scenario: Scenario) -> tuple[Array, Array, Array, Array, NDArray[np.bool_]]:
    """The data-independent KF quantities of an LTI scenario, computed once.

    Per update u: the gain K_u (U, n, m) and S_u^-1 (U, m, m); per step end k: P_k^-1
    (K+1, n, n) and whether NEES is defined there (the pivot rule of the metrics).
    """
    from beliefsim import entries as en

    sc = scenario
    m_ = sc.filter_motion()
    s_ = sc.filter_sensors()[0]
    A = np.asarray(m_.A)  # type: ignore[attr-defined]
    Q = np.asarray(m_.Q_step)  # type: ignore[attr-defined]
    C, R = np.asarray(s_.C), np.asarray(s_.noise_cov)  # type: ignore[attr-defined]
    n = A.shape[0]
    every = sc.sensors[0].every
    P = np.array(sc.initial_cov, dtype=np.float64)
    gains, sinv, pinv, ok = [], [], [np.zeros((n, n))], [False]
    for k in range(1, sc.steps + 1):
        P = A @ P @ A.T + Q
        P = 0.5 * (P + P.T)
        if k % every == 0:
            S = C @ P @ C.T + R
            S = 0.5 * (S + S.T)
            Kg = np.linalg.solve(S, C @ P).T
            IKH = np.eye(n) - Kg @ C
            P = IKH @ P @ IKH.T + Kg @ R @ Kg.T
            P = 0.5 * (P + P.T)
            gains.append(Kg)
            sinv.append(np.linalg.inv(S))
        _, good = en.ldl_quadratic(en.const_mat(P), [0.0] * n, PIVOT_RTOL)
        ok.append(bool(good))
        pinv.append(np.linalg.inv(P) if good else np.zeros((n, n)))
    pinv[0] = np.zeros((n, n))
    _, good0 = en.ldl_quadratic(en.const_mat(np.array(sc.initial_cov)), [0.0] * n, PIVOT_RTOL)
    if good0:
        pinv[0] = np.linalg.inv(np.array(sc.initial_cov))
        ok[0] = True
    m = C.shape[0]
    return (
        np.array(gains).reshape(-1, n, m),
        np.array(sinv).reshape(-1, m, m),
        np.array(pinv),
        np.array(ok),
        np.array(A @ np.zeros(n)),
    )


def lanes(scenario: Scenario) -> bool:
    """The kernels that run the runs of a block as vector lanes (time-major draws)."""
    if is_lti(scenario):
        return True
    return (
        motion_kind_of(scenario.motion).lanes == "dd"
        and len(scenario.sensors) == 1
        and len(scenario.sensors[0].measurement_names) == 2
    )


def compiled_draws_ok() -> bool:
    """True when the compiled generator reproduces the installed numpy's normals
    (checked once per process, see engine._rng.ziggurat_tables)."""
    from beliefsim.engine import _rng

    try:
        _rng.ziggurat_tables()
    except _rng.GeneratorMismatch:
        return False
    return True


def fuses(scenario: Scenario) -> bool:
    """The kernels that can draw their own noise (mode 1 of the lane kernels): q1's
    shape (linear, n = m = 2) and differential drive with one 2-component sensor,
    while the compiled generator is numpy's."""
    sc = scenario
    if not (supports(sc) and lanes(sc)) or not compiled_draws_ok():
        return False
    if is_lti(sc):
        return (
            len(sc.state_names) == 2
            and len(sc.sensors[0].measurement_names) == 2
            and (np.shape(sc.truth_motion().noise_cov) == (2, 2))
        )
    return True


def _source(draws: Draws | None, seeds: NDArray[np.uint64]) -> Noise:
    """The lane kernels' noise source: draws already made, or each run's stream words
    for the lanes to draw from (``own``); see engine._noise."""
    d2, d3 = np.zeros((1, 1)), np.zeros((1, 1, 1))
    if draws is not None:
        nw = np.zeros((1, 4), dtype=np.uint64)
        ki, wi, fi = np.zeros(1, dtype=np.uint64), np.zeros(1), np.zeros(1)
        return Noise(False, draws.e0, draws.w, draws.z[0], nw, nw, nw, ki, wi, fi, 0.0, 0.0)
    from beliefsim.engine import _rng

    # the streams of make_streams(seed, S): children 2 initial, 0 process, 3 the sensor
    initial, process, sensor = _stream_words(seeds, (2, 0, 3))
    ki, wi, fi, r_tail, inv_r = _rng.ziggurat_tables()
    return Noise(True, d2, d3, d3, initial, process, sensor, ki, wi, fi, r_tail, inv_r)


def _stream_words(seeds: NDArray[np.uint64], children: tuple[int, ...]) -> list[Any]:
    """SeedSequence(seed).spawn(...)[c].generate_state(4, uint64) of every seed, per child
    (the words PCG64 is seeded from), vectorised over the seeds."""
    from beliefsim.engine.seeding import generate_state_u64, pool

    return [np.ascontiguousarray(generate_state_u64(pool(seeds, c), 4)) for c in children]


def run_chunk_fused(scenario: Scenario, seeds: NDArray[np.uint64], first_run: int = 0) -> Any:
    """The ChunkStats of a chunk whose noise the kernel draws itself (``fuses``): the
    same numbers as drawing first, without writing and reading the draws."""
    return filter_chunk_fast(scenario, None, seeds, first_run)


def draw_chunk_fast(
    scenario: Scenario, seeds: NDArray[np.uint64], work: Workspace | None = None
) -> Draws:
    """draw_chunk(layout="time") compiled: the same normals to the bit (numpy's PCG64
    and ziggurat in engine._rng), drawn over the runs in parallel, for one sensor."""
    from beliefsim.engine import _rng

    sc = scenario
    (sensor,) = sc.truth_sensors()
    motion = sc.truth_motion()
    N, K = len(seeds), sc.steps
    M = len(schedule(K, sc.sensors[0].every))
    new = work.get if work is not None else (lambda _name, shape: np.empty(shape))
    e0 = new("e0", (motion.n, N))
    w = new("w", (K, motion.nw, N))
    z = new("z0", (M, sensor.m, N))
    # the streams of make_streams(seed, S): children 0 process, 2 initial, 3 the sensor
    words = _stream_words(seeds, (0, 2, 3))
    ki, wi, fi, r_tail, inv_r = _rng.ziggurat_tables()
    e3 = e0.reshape(1, *e0.shape)
    _rng.draw_time_major(words[0], words[1], words[2], e3, w, z, BLOCK, ki, wi, fi, r_tail, inv_r)
    return Draws(e0=e0, w=w, z=(z,))


def filter_chunk_lti(
    scenario: Scenario,
    draws: Draws | None,
    seeds: NDArray[np.uint64],
    first_run: int = 0,
    work: Workspace | None = None,
) -> ChunkStats:
    """ChunkStats of an LTI chunk: only the means move per run; the rest computed once."""
    from beliefsim.engine._kernel_lti import kernel_lti2_lanes, kernel_lti_lanes

    sc = scenario
    K = sc.steps
    N = len(seeds)
    key = (sc.filter, sc.motion, sc.sensors, sc.steps, sc.dt, sc.initial_cov)
    entry = _LTI_CACHE.get("entry")
    if entry is None or entry[0] != key:
        entry = (key, lti_sequence(sc))
        _LTI_CACHE["entry"] = entry  # one assignment: threads see an old or a new pair
    Kg, Sinv, Pinv, ok, _ = entry[1]
    tm = sc.truth_motion()
    ts = sc.truth_sensors()[0]
    if not np.array_equal(tm.A, sc.filter_motion().A):  # type: ignore[attr-defined]
        raise ValueError("fast path: the filter's A must be the truth's")
    U = len(schedule(K, sc.sensors[0].every))
    acc = _Acc(N, K, U)

    def f64(a: Any) -> Array:
        return np.array(a, dtype=np.float64, order="C")

    model = LTI(
        every=sc.sensors[0].every, dt=float(sc.dt), A=f64(tm.A),  # type: ignore[attr-defined]
        Bu=f64(_per_step_Bu(sc, np.asarray(tm.B))),  # type: ignore[attr-defined]
        Lw=f64(noise_factor(tm.noise_cov)), C=f64(ts.C),  # type: ignore[attr-defined]
        Lz=f64(noise_factor(ts.noise_cov)), x0=f64(sc.initial_state),
        L0=f64(noise_factor(np.array(sc.initial_cov))),
        Kg=f64(Kg), Sinv=f64(Sinv), Pinv=f64(Pinv), nees_ok=np.array(ok),
    )  # fmt: skip
    if draws is None and not fuses(sc):
        raise ValueError("fast path: this scenario's kernel reads drawn noise (see fuses)")
    if draws is None or (
        draws.w.shape[0] == K and Kg.shape[1:] == (2, 2) and np.shape(tm.noise_cov) == (2, 2)
    ):  # q1's shape, runs of a block as vector lanes
        kernel_lti2_lanes(N, K, model, _source(draws, seeds), acc.sums())
    else:  # time-major draws, any n and m: lanes
        kernel_lti_lanes(K, model, _source(draws, seeds), acc.sums())
    return acc.stats(seeds, first_run, K, False)


_LTI_CACHE: dict[str, Any] = {}


def _per_step_Bu(sc: Scenario, B: Array) -> Array:
    """B u of every step (K, n): one product for held inputs, one per step of a schedule
    (a product per step costs a chunk of the compiled q1 kernel's time)."""
    if not sc.segments:
        return np.tile(B @ np.asarray(sc.control, dtype=np.float64), (sc.steps, 1))
    return np.array([B @ u for u in sc.controls()])


def filter_chunk_fast(
    scenario: Scenario,
    draws: Draws | None,
    seeds: NDArray[np.uint64],
    first_run: int = 0,
    work: Workspace | None = None,
) -> Any:
    """The ChunkStats of a chunk from the compiled kernel (truth simulated inside);
    ``draws`` None: the kernel draws the noise itself (only where ``fuses``)."""
    if is_lti(scenario):
        return filter_chunk_lti(scenario, draws, seeds, first_run, work)
    sc = scenario
    if not (supports(sc) and motion_kind_of(sc.motion).lanes == "dd"):
        raise ValueError("fast path: the kernels run linear models or the differential drive")
    K = sc.steps
    N = len(seeds)
    tm = sc.truth_motion()
    fm = sc.filter_motion()
    ts = sc.truth_sensors()[0]
    fs = sc.filter_sensors()[0]
    spec = sc.sensors[0]
    U = len(schedule(K, spec.every))
    wheel = np.stack(tm.speeds(sc.controls()), axis=-1)  # type: ignore[attr-defined]
    C = np.asarray(getattr(ts, "C", np.zeros((2, 3))), dtype=np.float64)
    landmark = np.asarray(getattr(ts, "landmark", np.zeros(2)), dtype=np.float64)
    acc = _Acc(N, K, U)

    def f64(a: Any) -> Array:  # one signature: fresh, writable, C-contiguous float64
        return np.array(a, dtype=np.float64, order="C")

    if draws is not None and draws.w.shape[0] != K:
        raise ValueError("fast path: the kernels read time-major draws (layout='time')")
    from beliefsim.engine import _kernel_dd

    dd_lanes: Any = _kernel_dd.kernel_dd_lanes
    model = DiffDrive2(
        range_bearing=spec.is_landmark, every=spec.every, dt=float(sc.dt),
        wheel=f64(wheel), Lw=f64(noise_factor(tm.noise_cov)), Sw=f64(fm.noise_cov), C=f64(C),
        landmark=f64(landmark), Lz=f64(noise_factor(ts.noise_cov)), R=f64(fs.noise_cov),
        x0=f64(sc.initial_state), L0=f64(noise_factor(np.array(sc.initial_cov))),
        P0=f64(sc.initial_cov), rtol=PIVOT_RTOL,
    )  # fmt: skip
    dd_lanes(N, K, model, _source(draws, seeds), acc.sums())
    return acc.stats(seeds, first_run, K, True)


class _Acc:
    """What the kernels accumulate: per block and step, per block and update, per run."""

    def __init__(self, N: int, K: int, U: int) -> None:
        nb_ = (N + BLOCK - 1) // BLOCK
        self.bsum = np.zeros((nb_, 3, K + 1))  # NEES, squared position error, heading
        self.bcnt = np.zeros((nb_, K + 1), dtype=np.int64)
        self.bnis = np.zeros((nb_, U))
        self.bnis_cnt = np.zeros((nb_, U), dtype=np.int64)
        self.runs = np.zeros((6, N))  # NEES sum, count, NIS sum, count, sq pos, sq heading
        self.U = U

    def sums(self) -> Sums:
        return Sums(self.bsum, self.bcnt, self.bnis, self.bnis_cnt, self.runs, BLOCK)

    def stats(self, seeds: NDArray[np.uint64], first_run: int, K: int, heading: bool) -> ChunkStats:
        r = self.runs
        N = len(seeds)
        with np.errstate(invalid="ignore", divide="ignore"):
            return ChunkStats(
                first_run=first_run,
                seeds=seeds,
                nees_sum=self.bsum[:, 0].copy(),
                nees_count=self.bcnt,
                sq_pos_sum=self.bsum[:, 1].copy(),
                sq_head_sum=self.bsum[:, 2].copy(),
                nis_sum=self.bnis,
                nis_count=self.bnis_cnt,
                run_mean_nees=np.where(r[1] > 0, r[0] / r[1], math.nan),
                run_mean_nis=np.where(r[3] > 0, r[2] / r[3], math.nan),
                run_rmse_position=np.sqrt(r[4] / K),
                run_rmse_heading=np.sqrt(r[5] / K) if heading else np.full(N, math.nan),
                run_skipped=(self.U - r[3]).astype(np.int64),
            )

"""The Monte Carlo driver: N seeded runs of a scenario, chunk by chunk, on any engine.

Run i has the seed ``run_seeds(S, N)[i]`` (``SeedSequence(S).generate_state``,
a prefix-stable sequence: the first runs of a larger batch are the same runs),
so ``beliefsim run SCENARIO --seed <seed i>`` reproduces it exactly.

Statistics are accumulated as chunks of runs complete, never kept per step for
every run unless asked (``keep_runs``). Per-step sums are formed over fixed
blocks of runs and added in block order, so the results do not depend on the
chunk size, the number of workers or the order in which chunks finish. The
verdict and the formulas are in ``beliefsim.analysis.montecarlo``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.analysis.montecarlo import chi2_bands, verdict_of
from beliefsim.engine import rules
from beliefsim.engine.batch import BATCH_FILTERS, run_chunk
from beliefsim.engine.chunks import BLOCK, ChunkStats, run_chunk_onerun
from beliefsim.errors import MonteCarloError
from beliefsim.metrics import chi2_band
from beliefsim.record.mc import MonteCarloResult
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import update_slots

Array = NDArray[np.float64]

#: Runs per chunk (a multiple of BLOCK): large enough for whole-batch vector
#: operations to dominate, small enough to keep a chunk's arrays in a few hundred MB.
DEFAULT_CHUNK = 4 * BLOCK


def run_seeds(seed: int, runs: int) -> NDArray[np.uint64]:
    """The per-run seeds of a batch: SeedSequence(seed).generate_state(runs, uint64)."""
    out = np.random.SeedSequence(seed).generate_state(runs, np.uint64)
    return np.asarray(out, dtype=np.uint64)


@dataclass
class _Totals:
    K: int
    U: int
    nees_sum: Array = field(init=False)
    nees_count: NDArray[np.int64] = field(init=False)
    sq_pos_sum: Array = field(init=False)
    sq_head_sum: Array = field(init=False)
    nis_sum: Array = field(init=False)
    nis_count: NDArray[np.int64] = field(init=False)
    series: dict[str, Array] = field(default_factory=dict)  # SLAM (chunks.MAP_SERIES)

    def __post_init__(self) -> None:
        self.nees_sum = np.zeros(self.K + 1)
        self.nees_count = np.zeros(self.K + 1, dtype=np.int64)
        self.sq_pos_sum = np.zeros(self.K + 1)
        self.sq_head_sum = np.zeros(self.K + 1)
        self.nis_sum = np.zeros(self.U)
        self.nis_count = np.zeros(self.U, dtype=np.int64)

    def add(self, c: ChunkStats) -> None:
        for b in range(c.nees_sum.shape[0]):  # block by block, in run order
            self.nees_sum += c.nees_sum[b]
            self.nees_count += c.nees_count[b]
            self.sq_pos_sum += c.sq_pos_sum[b]
            self.sq_head_sum += c.sq_head_sum[b]
            self.nis_sum += c.nis_sum[b]
            self.nis_count += c.nis_count[b]
            for name, sums in c.series.items():
                self.series[name] = self.series.get(name, 0) + sums[b]


#: The per-run statistics every batch has (ChunkStats fields, results.npz arrays).
RUN_KEYS = ("run_mean_nees", "run_mean_nis", "run_rmse_position", "run_rmse_heading",
            "run_skipped")  # fmt: skip


def _chunks(runs: int, chunk: int) -> Iterator[tuple[int, int]]:
    for r0 in range(0, runs, chunk):
        yield r0, min(runs, r0 + chunk)


ENGINES = ("auto", "numba", "numpy")

#: Filters whose stack functions the numpy engine calls a chunk at a time
#: (engine/stacked.py: the UKF's and the PF's own ``predict_stack``/``update_stack``).
STACKED_FILTERS = ("ukf", "pf")
#: Filters the numpy engine runs.
NUMPY_FILTERS = (*BATCH_FILTERS, *STACKED_FILTERS)

#: ``auto`` runs the compiled path only for a batch of at least this many run-steps
#: (runs x steps): the numpy path does 2 x 10^7 q2b run-steps in about 2 s here
#: (docs/decisions/0013), and only where its kernels are already compiled: the first
#: compile after an install takes about a minute, so ``auto`` never compiles
#: (``beliefsim compile`` does, decision 0018).
AUTO_COMPILE_RUN_STEPS = 20_000_000


def resolve_engine(
    engine: str, scenario: Scenario, keep_runs: bool = False, runs: int | None = None
) -> str:
    """Which path runs: "numba" (compiled), "numpy" (batched: KF, EKF, UKF, PF, with
    landmark maps, range-only and bearing-only sensors, gates, biases, odometry and
    models in Python: ``Scenario.mapped``) or "one-run" (run by run: a Python model
    read back from a record cannot run at all; kept as the reference path).

    ``auto``: the compiled path when numba is installed, it covers the scenario, the
    batch is big enough to gain from it (AUTO_COMPILE_RUN_STEPS; ``runs`` None: big
    enough) and its kernels are already compiled (``fast.compiled``); else numpy.
    """
    from beliefsim.engine import fast

    if engine not in ENGINES:
        raise MonteCarloError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    kind = scenario.filter.type
    if kind not in NUMPY_FILTERS or not rules.batched(scenario):
        if engine == "numba":
            raise MonteCarloError(
                "--engine numba: runs KF/EKF with one linear or range/bearing sensor of one "
                "landmark; use --engine auto"
            )
        return "one-run"
    if engine == "numba":
        if not fast.available():
            raise MonteCarloError("--engine numba: needs numba: pip install 'beliefsim[fast]'")
        if not fast.supports(scenario) or keep_runs:
            raise MonteCarloError(
                "--engine numba: runs KF/EKF (linear models, or the differential drive with "
                "one 2-component linear or range/bearing sensor of one landmark) and no "
                "--keep-runs; use --engine numpy"
            )
        return "numba"
    if engine == "auto" and would_compile(scenario, keep_runs, runs) and fast.compiled(scenario):
        return "numba"
    return "numpy"


def would_compile(scenario: Scenario, keep_runs: bool = False, runs: int | None = None) -> bool:
    """True when the compiled path covers this batch and it is big enough to gain from it
    (AUTO_COMPILE_RUN_STEPS): ``auto`` then runs it if its kernels are already compiled
    (``fast.compiled``), and the numpy path with a note to run ``beliefsim compile``
    otherwise, so a first batch never waits for a compile (decision 0018)."""
    from beliefsim.engine import fast

    big = runs is None or runs * scenario.steps >= AUTO_COMPILE_RUN_STEPS
    return (
        big
        and not keep_runs
        and scenario.filter.type in NUMPY_FILTERS
        and rules.batched(scenario)
        and fast.available()
        and fast.supports(scenario)
    )


#: What ``auto`` says when it ran the numpy path for want of a compile.
COMPILE_HINT = (
    "note: the compiled engine would run this batch faster, but its kernels are not "
    "built yet: `beliefsim compile` builds them once (one to two minutes)"
)


def _worker_init(threads: int) -> None:
    import os

    os.environ["NUMBA_NUM_THREADS"] = str(threads)


def _chunk_job(args: tuple[Scenario, NDArray[np.uint64], int, bool, str]) -> ChunkStats:
    scenario, seeds, first, keep, engine = args
    if engine == "numba":
        from beliefsim.engine.draws import _WORKSPACE, draw_chunk
        from beliefsim.engine.fast import (
            compiled_draws_ok,
            draw_chunk_fast,
            filter_chunk_fast,
            fuses,
            run_chunk_fused,
        )

        if fuses(scenario):  # the kernel draws each lane's noise itself
            fused: ChunkStats = run_chunk_fused(scenario, seeds, first)
            return fused
        draws = (  # the runs of a block are vector lanes: time-major draws
            draw_chunk_fast(scenario, seeds, _WORKSPACE)
            if compiled_draws_ok()
            else draw_chunk(scenario, seeds, _WORKSPACE, layout="time")
        )
        stats: ChunkStats = filter_chunk_fast(scenario, draws, seeds, first, _WORKSPACE)
        return stats
    if engine == "numpy":
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported after
            if scenario.filter.type in STACKED_FILTERS or scenario.slam_sensor is not None:
                from beliefsim.engine.draws import _WORKSPACE
                from beliefsim.engine.stacked import run_chunk_stacked

                return run_chunk_stacked(scenario, seeds, first, keep, _WORKSPACE)
            return run_chunk(scenario, seeds, first, keep)
    return run_chunk_onerun(scenario, seeds, first, keep)  # maps, own models: run by run


def monte_carlo(
    scenario: Scenario,
    runs: int,
    seed: int,
    *,
    chunk: int = DEFAULT_CHUNK,
    workers: int = 1,
    dask: str | None = None,
    keep_runs: bool = False,
    on_chunk: Callable[[int], None] | None = None,
    engine: str = "auto",
) -> MonteCarloResult:
    """Run ``runs`` seeded runs of ``scenario`` and return their statistics."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs <= 0:
        raise MonteCarloError(f"--runs: expected a positive integer, got {runs!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk <= 0:
        raise MonteCarloError(f"--chunk: expected a positive integer, got {chunk!r}")
    # work goes out in whole statistics blocks, so any chunk size gives the same sums
    chunk = -(-chunk // BLOCK) * BLOCK
    if workers <= 0:
        raise MonteCarloError(f"--workers: expected a positive integer, got {workers}")
    if scenario.data is not None:
        raise MonteCarloError(
            "a data run filters one recorded log: Monte Carlo draws its runs from the "
            "simulator (a scenario without [data]); `beliefsim run` filters the log"
        )
    path = resolve_engine(engine, scenario, keep_runs, runs)
    seeds = run_seeds(seed, runs)
    K = scenario.steps
    slots = update_slots(scenario)
    totals = _Totals(K, len(slots[0]))
    per_run: dict[str, list[Array]] = {key: [] for key in RUN_KEYS}
    kept: dict[str, list[Array]] = {}
    jobs = [(scenario, seeds[a:b], a, keep_runs, path) for a, b in _chunks(runs, chunk)]
    pending: dict[int, ChunkStats] = {}
    next_first = 0

    def take(c: ChunkStats) -> None:
        nonlocal next_first
        pending[c.first_run] = c
        while next_first in pending:  # combine strictly in run order
            d = pending.pop(next_first)
            totals.add(d)
            for key in RUN_KEYS:
                per_run[key].append(getattr(d, key))
            for key, arr in d.runs_extra.items():  # SLAM's (chunks.map_stats)
                per_run.setdefault(key, []).append(arr)
            for key, arr in d.kept.items():
                kept.setdefault(key, []).append(arr)
            next_first += len(d.seeds)
        if on_chunk is not None:
            on_chunk(len(c.seeds))

    if dask is not None:
        _run_dask(dask, jobs, take)
    elif workers > 1 and len(jobs) > 1:
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # spawn, not fork: a forked child of a process that ran the compiled kernel's
        # thread pool can hang or die; each worker gets its share of the cores
        threads = max(1, (os.cpu_count() or 1) // workers)
        with ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
            initargs=(threads,),
        ) as pool:
            futures = [pool.submit(_chunk_job, j) for j in jobs]
            for f in as_completed(futures):
                take(f.result())
    else:
        for j in jobs:
            take(_chunk_job(j))

    arrays = _arrays(scenario, seeds, totals, slots, per_run, kept)
    _require_finite_runs(scenario, arrays)
    verdict = verdict_of(arrays["run_mean_nees"], len(scenario.state_names))
    map_verdict = None
    if "run_mean_nees_map_per_dof" in arrays:  # SLAM: robot and map together
        map_verdict = verdict_of(arrays["run_mean_nees_map_per_dof"], 1,
                                 "time-averaged NEES of robot and map per dof", "1")  # fmt: skip
    return MonteCarloResult(
        scenario=scenario, seed=seed, runs=runs, arrays=arrays, verdict=verdict, engine=path,
        map_verdict=map_verdict,
    )  # fmt: skip


def _require_finite_runs(scenario: Scenario, arrays: dict[str, Array]) -> None:
    """NumericalError naming the first run whose numbers left the finite ones (overflow
    from huge inputs): its seed, with the one-run command that names the step."""
    from beliefsim.errors import NumericalError

    bad = ~np.isfinite(arrays["run_rmse_position"]) | np.isinf(arrays["run_mean_nees"])
    bad |= np.isinf(arrays["run_mean_nis"])
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        seed = int(arrays["seeds"][i])
        raise NumericalError(
            f"run {i} (seed {seed}) left the finite numbers: inputs too large for doubles "
            f"(dt, controls, wheel radius) or an unstable model; `beliefsim run` of this "
            f"scenario with --seed {seed} names the step"
        )


def dask_client(address: str) -> tuple[Any, Any]:
    """(dask.distributed, a Client of the scheduler at ``address``); MonteCarloError,
    one line, when dask is not installed or the scheduler cannot be reached."""
    import importlib

    try:
        dd: Any = importlib.import_module("dask.distributed")  # untyped: used as Any
    except ImportError:
        raise MonteCarloError(
            "--dask: needs dask.distributed: pip install 'beliefsim[distributed]'"
        ) from None
    try:
        return dd, dd.Client(address, timeout="5s")
    except (OSError, TimeoutError) as e:
        raise MonteCarloError(f"--dask {address}: cannot reach the scheduler: {e}") from None


def _run_dask(
    address: str,
    jobs: list[tuple[Scenario, NDArray[np.uint64], int, bool, str]],
    take: Callable[[ChunkStats], None],
) -> None:
    dd, client = dask_client(address)
    try:
        futures = [client.submit(_chunk_job, j, pure=False) for j in jobs]
        for f in dd.as_completed(futures):
            take(f.result())
    finally:
        client.close()


def _arrays(
    scenario: Scenario,
    seeds: NDArray[np.uint64],
    t: _Totals,
    slots: tuple[NDArray[np.int64], ...],
    per_run: dict[str, list[Array]],
    kept: dict[str, list[Array]],
) -> dict[str, Array]:
    n = len(scenario.state_names)
    N = len(seeds)
    K = scenario.steps
    with np.errstate(invalid="ignore", divide="ignore"):
        anees = np.where(t.nees_count > 0, t.nees_sum / t.nees_count, np.nan)
        anis = np.where(t.nis_count > 0, t.nis_sum / t.nis_count, np.nan)
    # update order: by step, then sensor, then landmark (the engine's order)
    update_k, update_sensor, _ = slots
    dofs = np.array(
        [len(scenario.sensors[j].measurement_names) for j in update_sensor.tolist()], np.int64
    )
    anees_lo, anees_hi = chi2_bands(n, t.nees_count)
    anis_lo = np.full(len(update_k), np.nan)
    anis_hi = np.full(len(update_k), np.nan)
    for u, (cnt, m) in enumerate(zip(t.nis_count.tolist(), dofs.tolist(), strict=True)):
        if cnt > 0:
            anis_lo[u], anis_hi[u] = chi2_band(m, cnt)
    arrays: dict[str, Array] = {
        "seeds": seeds,  # type: ignore[dict-item]
        "t": np.arange(K + 1, dtype=np.float64) * scenario.dt,
        "anees": anees,
        "anees_runs": t.nees_count,  # type: ignore[dict-item]
        "anees_lo": anees_lo,
        "anees_hi": anees_hi,
        "rmse_position": np.sqrt(t.sq_pos_sum / N),
        "rmse_heading": np.sqrt(t.sq_head_sum / N) if scenario.pose else np.full(K + 1, np.nan),
        "update_k": update_k,  # type: ignore[dict-item]
        "update_sensor": update_sensor,  # type: ignore[dict-item]
        "nis_dof": dofs,  # type: ignore[dict-item]
        "anis": anis,
        "anis_runs": t.nis_count,  # type: ignore[dict-item]
        "anis_lo": anis_lo,
        "anis_hi": anis_hi,
    }
    for key, parts in per_run.items():
        arrays[key] = np.concatenate(parts)
    if t.series:
        arrays |= _map_arrays(t.series)
    for key, parts in kept.items():
        arrays[f"kept_{key}"] = np.concatenate(parts)
    return arrays


def _map_arrays(series: dict[str, Array]) -> dict[str, Array]:
    """A SLAM batch's per-step arrays: the whole state's ANEES (robot and placed
    landmarks), its band (chi-square of the summed dof over the runs, per run), the mean
    dof, and the map's RMSE over every placed landmark of every run."""
    from beliefsim.metrics import chi2_quantile

    cnt = series["map_nees_count"]
    dof_sum = series["map_dof_sum"]
    lo = np.full(len(cnt), np.nan)
    hi = np.full(len(cnt), np.nan)
    for k, (c, d) in enumerate(zip(cnt.tolist(), dof_sum.tolist(), strict=True)):
        if c > 0 and d > 0:
            lo[k] = chi2_quantile(0.025, int(d)) / c
            hi[k] = chi2_quantile(0.975, int(d)) / c
    with np.errstate(invalid="ignore", divide="ignore"):
        placed = series["map_placed_sum"]
        return {
            "anees_map": np.where(cnt > 0, series["map_nees_sum"] / cnt, np.nan),
            "anees_map_lo": lo,
            "anees_map_hi": hi,
            "anees_map_dof": np.where(cnt > 0, dof_sum / cnt, np.nan),
            "anees_map_runs": np.asarray(cnt, dtype=np.int64),
            "map_rmse": np.where(placed > 0, np.sqrt(series["map_sq_sum"] / placed), np.nan),
        }

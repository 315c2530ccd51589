"""One chunk of Monte Carlo runs, advanced together step by step (numpy path).

For a chunk of per-run seeds: every run's noise is drawn from its own streams
exactly as ``beliefsim run --seed`` draws it (``sim.streams``; blocks in time
order), then truth, sensors and filter of all runs advance together, time-major,
with matrices held one array per entry (``beliefsim.entries``). Nothing per step is
kept for every run unless asked: the chunk returns per-step sums over fixed
blocks of runs (so the totals do not depend on the chunking) and per-run
statistics (mean NEES, mean NIS, RMSE, skipped updates).

The filter is the EKF of the SPEC written for batches (on linear models it is
the KF, and its covariance, which then does not depend on the data, is computed
once for the whole chunk). Results equal the one-run path to round-off: tests
hold run i of a chunk to ``beliefsim run --seed seeds[i]``.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.engine.seeding import StreamFactory, pcg64_states
from beliefsim.errors import ModelError
from beliefsim.gaussian import noise_factor
from beliefsim.metrics import PIVOT_RTOL
from beliefsim.models.base import MeasurementModel
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import schedule

Array = NDArray[np.float64]

#: Runs per statistics block: per-step sums are formed over these fixed blocks
#: of consecutive runs and added in block order, so any chunking that cuts at
#: block boundaries gives the same bytes.
BLOCK = 1024

#: NEES is undefined where a pivot of P = L D L^T is not above this times max diag(P).
NEES_RTOL = PIVOT_RTOL

#: Threads that draw a chunk's normals (each run's own streams, so the same numbers
#: whatever the count); the compiled filter then uses every core.
DRAW_THREADS = min(2, os.cpu_count() or 1)

#: Filters the batched engine runs (KF == EKF on linear models).
BATCH_FILTERS = ("kf", "ekf")


@dataclass
class ChunkStats:
    """What one chunk contributes. Per-step arrays are (blocks, K + 1), per-update (blocks, U)."""

    first_run: int
    seeds: NDArray[np.uint64]
    nees_sum: Array
    nees_count: NDArray[np.int64]
    sq_pos_sum: Array
    sq_head_sum: Array
    nis_sum: Array
    nis_count: NDArray[np.int64]
    inside_nis: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    # per run (N,)
    run_mean_nees: Array = field(default_factory=lambda: np.zeros(0))
    run_mean_nis: Array = field(default_factory=lambda: np.zeros(0))
    run_rmse_position: Array = field(default_factory=lambda: np.zeros(0))
    run_rmse_heading: Array = field(default_factory=lambda: np.zeros(0))
    run_skipped: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    # --keep-runs / tests: per run and step end (N, K + 1[, ...]), per update (N, U)
    kept: dict[str, Array] = field(default_factory=dict)


def _block_sums(x: Array, n_blocks: int) -> Array:
    """Sums of x (N,) over consecutive blocks of BLOCK runs (the last may be short)."""
    starts = np.arange(0, len(x), BLOCK)
    out: Array = np.add.reduceat(x, starts) if len(x) else np.zeros(0)
    assert len(out) == n_blocks
    return out


def _into_time_major(a: Array, out: Array, runs_per_copy: int = 256) -> None:
    """out (T, c, b) <- a (b, T, c), copied a few hundred runs at a time (cache friendly)."""
    for r0 in range(0, a.shape[0], runs_per_copy):
        out[..., r0 : r0 + runs_per_copy] = a[r0 : r0 + runs_per_copy].transpose(1, 2, 0)


def _full(a: en.Entry, N: int) -> Array:
    return np.broadcast_to(np.asarray(a, dtype=np.float64), (N,))


def check_batchable(scenario: Scenario) -> None:
    """Raise ModelError when the batched engine cannot run this scenario's filter."""
    if scenario.filter.type not in BATCH_FILTERS:
        raise ModelError(
            f"filter.type: the batched engine runs {', '.join(BATCH_FILTERS)}, "
            f"got {scenario.filter.type!r}"
        )


@dataclass(frozen=True, eq=False)
class Draws:
    """The standard normals of a chunk, time-major: e0 (n, N), w (K, nw, N), z[j] (M_j, m, N)."""

    e0: Array
    w: Array
    z: tuple[Array, ...]


@dataclass(frozen=True, eq=False)
class TruthChunk:
    """Truth x (K + 1, n, N) and measurements z[j] (M_j, m, N) of a chunk; the schedule."""

    x: Array
    z: tuple[Array, ...]
    steps: tuple[NDArray[np.int64], ...]


class Workspace:
    """Large work arrays reused from chunk to chunk (a fresh 100 MB array costs more in
    page faults than filling it). One per process; arrays handed out stay valid until
    the same name is asked for again."""

    def __init__(self) -> None:
        self._arrays: dict[str, Array] = {}

    def get(self, name: str, shape: tuple[int, ...]) -> Array:
        a = self._arrays.get(name)
        if a is None or a.shape != shape:
            a = np.empty(shape)
            self._arrays[name] = a
        return a


class _ThreadWorkspace(threading.local):
    """One Workspace per thread: chunks that run in threads (a Dask worker's) never share."""

    def __init__(self) -> None:
        self.work = Workspace()

    def get(self, name: str, shape: tuple[int, ...]) -> Array:
        return self.work.get(name, shape)


_WORKSPACE: Any = _ThreadWorkspace()


def draw_chunk(
    scenario: Scenario,
    seeds: NDArray[np.uint64],
    work: Workspace | None = None,
    layout: str = "time",
) -> Draws:
    """Each run's normals from its own streams, in the one-run path's order and shapes.

    Drawn BLOCK runs at a time into a reused staging buffer, then copied
    time-major into place: page faults and cache misses stay off the hot path.
    """
    N = len(seeds)
    K = scenario.steps
    motion = scenario.truth_motion()
    n, nw = motion.n, motion.nw
    sensors = scenario.truth_sensors()
    S = len(sensors)
    counts = [len(schedule(K, s.every)) for s in scenario.sensors]
    new = work.get if work is not None else (lambda _name, shape: np.empty(shape))
    if layout == "run":  # run-major (N, T, c): what a per-run compiled loop reads best
        return _draw_run_major(scenario, seeds, new, counts)
    e0 = new("e0", (n, N))
    w = new("w", (K, nw, N))
    z = [new(f"z{j}", (c, s.m, N)) for j, (c, s) in enumerate(zip(counts, sensors, strict=True))]
    starts = list(range(0, N, BLOCK))

    def draw_blocks(mine: list[int]) -> None:
        # one thread's blocks, with its own generator and staging buffers: numpy fills
        # the normals without the GIL, so two threads overlap their draws
        stage_w = np.empty((min(N, BLOCK), K, nw))
        stage_z = [np.empty((min(N, BLOCK), c, s.m)) for c, s in zip(counts, sensors, strict=True)]
        stage_0 = np.empty((min(N, BLOCK), n))
        # the streams of make_streams(seed, S): children 0 process, 2 initial, 3 + j sensors
        factory = StreamFactory()
        for r0 in mine:
            r1 = min(N, r0 + BLOCK)
            block = seeds[r0:r1]
            process = pcg64_states(block, 0)
            initial = pcg64_states(block, 2)
            sensor_states = [pcg64_states(block, 3 + j) for j in range(S)]
            for r in range(r1 - r0):
                factory.use(initial[r]).standard_normal(out=stage_0[r])
                factory.use(process[r]).standard_normal(out=stage_w[r])
                for j in range(S):
                    factory.use(sensor_states[j][r]).standard_normal(out=stage_z[j][r])
            b = r1 - r0
            e0[:, r0:r1] = stage_0[:b].T
            _into_time_major(stage_w[:b], w[..., r0:r1])
            for j in range(S):
                _into_time_major(stage_z[j][:b], z[j][..., r0:r1])

    threads = min(DRAW_THREADS, len(starts))
    if threads <= 1:
        draw_blocks(starts)
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(draw_blocks, [starts[i::threads] for i in range(threads)]))
    return Draws(e0=e0, w=w, z=tuple(z))


def _draw_run_major(
    scenario: Scenario, seeds: NDArray[np.uint64], new: Any, counts: list[int]
) -> Draws:
    """Draws with each run's block contiguous: e0 (N, n), w (N, K, nw), z[j] (N, M_j, m)."""
    N = len(seeds)
    motion = scenario.truth_motion()
    sensors = scenario.truth_sensors()
    S = len(sensors)
    e0 = new("r_e0", (N, motion.n))
    w = new("r_w", (N, scenario.steps, motion.nw))
    z = [new(f"r_z{j}", (N, c, s.m)) for j, (c, s) in enumerate(zip(counts, sensors, strict=True))]
    factory = StreamFactory()
    for r0 in range(0, N, BLOCK):
        block = seeds[r0 : r0 + BLOCK]
        process = pcg64_states(block, 0)
        initial = pcg64_states(block, 2)
        sensor_states = [pcg64_states(block, 3 + j) for j in range(S)]
        for i in range(len(block)):
            factory.use(initial[i]).standard_normal(out=e0[r0 + i])
            factory.use(process[i]).standard_normal(out=w[r0 + i])
            for j in range(S):
                factory.use(sensor_states[j][i]).standard_normal(out=z[j][r0 + i])
    return Draws(e0=e0, w=w, z=tuple(z))


def simulate_chunk(scenario: Scenario, draws: Draws, work: Workspace | None = None) -> TruthChunk:
    """Truth and measurements of a chunk (sim.truth for many runs at once)."""
    K = scenario.steps
    motion = scenario.truth_motion()
    n, nw = motion.n, motion.nw
    N = draws.e0.shape[1]
    L0 = en.const_mat(noise_factor(np.array(scenario.initial_cov)))
    Lw = en.const_mat(noise_factor(motion.noise_cov))
    u = (float(scenario.control[0]), float(scenario.control[1]))
    X = work.get("x", (K + 1, n, N)) if work is not None else np.empty((K + 1, n, N))
    # x_0 = state + L0 e (one-run: state + L0 @ e)
    x: en.Vec = [
        en.add(float(m0), en.dot(L0[i], list(draws.e0)))
        for i, m0 in enumerate(scenario.initial_state)
    ]
    for i in range(n):
        X[0, i] = x[i]
    for k in range(1, K + 1):
        w = en.matvec(Lw, [draws.w[k - 1, c] for c in range(nw)])
        x = motion.f_entries(x, u, w)
        for i in range(n):
            X[k, i] = x[i]
    zs: list[Array] = []
    steps = []
    for spec, model, e in zip(scenario.sensors, scenario.truth_sensors(), draws.z, strict=True):
        ks = schedule(K, spec.every)
        Lz = en.const_mat(noise_factor(model.noise_cov))
        shape = (len(ks), model.m, N)
        Z = work.get(f"zt{len(zs)}", shape) if work is not None else np.empty(shape)
        for i, k in enumerate(ks.tolist()):
            noise = en.matvec(Lz, list(e[i]))
            z = [en.add(h, v) for h, v in zip(model.h_entries(list(X[k])), noise, strict=True)]
            for c, a in enumerate(model.angular):
                Z[i, c] = wrap(np.asarray(z[c])) if a else z[c]
        zs.append(Z)
        steps.append(ks)
    return TruthChunk(x=X, z=tuple(zs), steps=tuple(steps))


def run_chunk(
    scenario: Scenario, seeds: NDArray[np.uint64], first_run: int = 0, keep: bool = False
) -> ChunkStats:
    """Simulate and filter the runs with ``seeds`` (one per run), all at once."""
    check_batchable(scenario)
    truth = simulate_chunk(scenario, draw_chunk(scenario, seeds, _WORKSPACE), _WORKSPACE)
    return filter_chunk(scenario, truth, seeds, first_run, keep)


def filter_chunk(
    scenario: Scenario,
    truth: TruthChunk,
    seeds: NDArray[np.uint64],
    first_run: int = 0,
    keep: bool = False,
) -> ChunkStats:
    """Filter a chunk whose truth and measurements are given, and gather its statistics."""
    check_batchable(scenario)
    K = scenario.steps
    motion = scenario.filter_motion()
    sensors = scenario.filter_sensors()
    n = motion.n
    N = truth.x.shape[2]
    heading = "theta" in scenario.state_names
    angular = motion.angular
    Rf = [en.const_mat(s.noise_cov) for s in sensors]
    mean: en.Vec = [float(v) for v in scenario.initial_state]
    P: en.Mat = en.const_mat(scenario.initial_cov)
    u = (float(scenario.control[0]), float(scenario.control[1]))
    steps_of = truth.steps
    due: dict[int, list[tuple[int, int]]] = {}
    for j, ks in enumerate(steps_of):
        for i, k in enumerate(ks.tolist()):
            due.setdefault(k, []).append((j, i))
    U = sum(len(ks) for ks in steps_of)

    nb = (N + BLOCK - 1) // BLOCK
    nees_sum = np.zeros((nb, K + 1))
    nees_count = np.zeros((nb, K + 1), dtype=np.int64)
    sq_pos_sum = np.zeros((nb, K + 1))
    sq_head_sum = np.zeros((nb, K + 1))
    nis_sum = np.zeros((nb, U))
    nis_count = np.zeros((nb, U), dtype=np.int64)
    run_nees_sum = np.zeros(N)
    run_nees_cnt = np.zeros(N, dtype=np.int64)
    run_nis_sum = np.zeros(N)
    run_nis_cnt = np.zeros(N, dtype=np.int64)
    run_sq_pos = np.zeros(N)
    run_sq_head = np.zeros(N)
    run_skipped = np.zeros(N, dtype=np.int64)
    kept: dict[str, Array] = {}
    if keep:
        kept = {
            "nees": np.full((N, K + 1), math.nan),
            "nis": np.full((N, U), math.nan),
            "mean": np.empty((N, K + 1, n)),
            "cov": np.empty((N, K + 1, n, n)),
            "truth": np.empty((N, K + 1, n)),
        }

    full_counts = np.diff(np.append(np.arange(0, N, BLOCK), N)).astype(np.int64)

    def step_end(k: int) -> None:
        x = truth.x[k]
        err = [x[i] - mean[i] for i in range(n)]
        for i, a in enumerate(angular):
            if a:
                err[i] = wrap(np.asarray(err[i]))
        q, ok = en.ldl_quadratic(P, err, NEES_RTOL)
        if isinstance(ok, bool | np.bool_):  # one verdict for the batch (P the same)
            nees_z = np.array(_full(q if ok else 0.0, N))
            good: Any = bool(ok)
            nees_count[:, k] = full_counts if ok else 0
        else:
            nees_z = np.where(ok, q, 0.0)
            good = ok
            nees_count[:, k] = _block_sums(ok.astype(np.int64), nb)
        nees_sum[:, k] = _block_sums(nees_z, nb)
        sq_pos = np.asarray(err[0] * err[0] + err[1] * err[1])
        sq_pos_sum[:, k] = _block_sums(np.array(_full(sq_pos, N)), nb)
        sq_h = np.asarray(err[2] * err[2]) if heading else None
        if sq_h is not None:
            sq_head_sum[:, k] = _block_sums(np.array(_full(sq_h, N)), nb)
        if k > 0:
            run_nees_sum[:] += nees_z
            run_nees_cnt[:] += good
            run_sq_pos[:] += sq_pos
            if sq_h is not None:
                run_sq_head[:] += sq_h
        if keep:
            kept["nees"][:, k] = np.where(good, nees_z, math.nan)
            kept["truth"][:, k] = np.stack([_full(v, N) for v in x], axis=-1)
            kept["mean"][:, k] = np.stack([_full(v, N) for v in mean], axis=-1)
            for r in range(n):
                for c in range(n):
                    kept["cov"][:, k, r, c] = _full(P[r][c], N)

    step_end(0)
    u_idx = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(1, K + 1):
            mean, P = motion.moments_entries(mean, P, u)
            for j, i in due.get(k, ()):
                z = list(truth.z[j][i])
                mean, P, nis, ok = _update(mean, P, z, sensors[j], Rf[j], angular)
                nis_full = np.array(_full(en.select(ok, nis, math.nan), N))
                good = ~np.isnan(nis_full)
                nis_z = np.where(good, nis_full, 0.0)
                nis_sum[:, u_idx] = _block_sums(nis_z, nb)
                nis_count[:, u_idx] = _block_sums(good.astype(np.int64), nb)
                run_nis_sum += nis_z
                run_nis_cnt += good
                run_skipped += ~good
                if keep:
                    kept["nis"][:, u_idx] = nis_full
                u_idx += 1
            step_end(k)

    with np.errstate(invalid="ignore", divide="ignore"):
        return ChunkStats(
            first_run=first_run,
            seeds=seeds,
            nees_sum=nees_sum,
            nees_count=nees_count,
            sq_pos_sum=sq_pos_sum,
            sq_head_sum=sq_head_sum,
            nis_sum=nis_sum,
            nis_count=nis_count,
            run_mean_nees=np.where(run_nees_cnt > 0, run_nees_sum / run_nees_cnt, math.nan),
            run_mean_nis=np.where(run_nis_cnt > 0, run_nis_sum / run_nis_cnt, math.nan),
            run_rmse_position=np.sqrt(run_sq_pos / K),
            run_rmse_heading=np.sqrt(run_sq_head / K) if heading else np.full(N, math.nan),
            run_skipped=run_skipped,
            kept=kept,
        )


def run_chunk_onerun(
    scenario: Scenario, seeds: NDArray[np.uint64], first_run: int = 0, keep: bool = False
) -> ChunkStats:
    """The statistics of a chunk from the one-run path, run by run.

    For the filters the batched engine does not run (UKF, PF): the same
    ChunkStats, from ``beliefsim run`` records, so Monte Carlo treats every
    filter alike (and the engine can be checked against it).
    """
    from beliefsim.record.summary import errors
    from beliefsim.sim.runner import run

    K = scenario.steps
    heading = "theta" in scenario.state_names
    U = sum(len(schedule(K, s.every)) for s in scenario.sensors)
    per = PerRun.empty(len(seeds), K, U, len(scenario.state_names), keep)
    nees, nis, sq_pos, sq_head, kept = per.nees, per.nis, per.sq_pos, per.sq_head, per.kept
    for r, seed in enumerate(seeds.tolist()):
        rec = run(scenario.with_seed(int(seed)))
        ends = rec.step_end()
        err = errors(rec)[ends]
        nees[r] = rec.nees[ends]
        nis[r] = rec.nis[rec.updates()]
        sq_pos[r] = err[:, 0] ** 2 + err[:, 1] ** 2
        if heading:
            sq_head[r] = err[:, 2] ** 2
        if keep:
            kept["mean"][r] = rec.mean[ends]
            kept["cov"][r] = rec.cov[ends]
            kept["truth"][r] = rec.truth[ends]
    return per.stats(seeds, first_run, heading)


@dataclass(eq=False)
class PerRun:
    """Each run's NEES (N, K+1), NIS (N, U) and squared errors (N, K+1), and with
    --keep-runs its means, covariances and truth: what stats_from_runs sums."""

    nees: Array
    nis: Array
    sq_pos: Array
    sq_head: Array
    kept: dict[str, Array]

    @classmethod
    def empty(cls, N: int, K: int, U: int, n: int, keep: bool) -> PerRun:
        kept: dict[str, Array] = {}
        if keep:
            kept = {
                "mean": np.empty((N, K + 1, n)),
                "cov": np.empty((N, K + 1, n, n)),
                "truth": np.empty((N, K + 1, n)),
            }
        nees, nis = np.full((N, K + 1), math.nan), np.full((N, U), math.nan)
        return cls(nees, nis, np.zeros((N, K + 1)), np.zeros((N, K + 1)), kept)

    def stats(self, seeds: NDArray[np.uint64], first_run: int, heading: bool) -> ChunkStats:
        if self.kept:
            self.kept["nees"], self.kept["nis"] = self.nees, self.nis
        K = self.nees.shape[1] - 1
        return stats_from_runs(
            seeds, first_run, K, heading, self.nees, self.nis, self.sq_pos, self.sq_head,
            self.kept,
        )  # fmt: skip


def stats_from_runs(
    seeds: NDArray[np.uint64],
    first_run: int,
    K: int,
    heading: bool,
    nees: Array,
    nis: Array,
    sq_pos: Array,
    sq_head: Array,
    kept: dict[str, Array] | None = None,
) -> ChunkStats:
    """ChunkStats from per-run arrays: NEES (N, K+1), NIS (N, U), squared errors (N, K+1).

    Block sums over runs with np.add.reduceat (deterministic for a given block).
    """
    N = len(seeds)
    good = ~np.isnan(nees)
    nees_z = np.where(good, nees, 0.0)
    gnis = ~np.isnan(nis)
    nis_z = np.where(gnis, nis, 0.0)
    starts = np.arange(0, N, BLOCK)

    def blocks(a: Array) -> Array:
        out: Array = np.add.reduceat(a, starts, axis=0)
        return out

    def iblocks(a: NDArray[np.bool_]) -> NDArray[np.int64]:
        out: NDArray[np.int64] = np.add.reduceat(a.astype(np.int64), starts, axis=0)
        return out

    with np.errstate(invalid="ignore", divide="ignore"):
        cnt = good[:, 1:].sum(axis=1)
        ncnt = gnis.sum(axis=1)
        return ChunkStats(
            first_run=first_run,
            seeds=seeds,
            nees_sum=blocks(nees_z),
            nees_count=iblocks(good),
            sq_pos_sum=blocks(sq_pos),
            sq_head_sum=blocks(sq_head),
            nis_sum=blocks(nis_z),
            nis_count=iblocks(gnis),
            run_mean_nees=np.where(cnt > 0, nees_z[:, 1:].sum(axis=1) / cnt, math.nan),
            run_mean_nis=np.where(ncnt > 0, nis_z.sum(axis=1) / ncnt, math.nan),
            run_rmse_position=np.sqrt(sq_pos[:, 1:].sum(axis=1) / K),
            run_rmse_heading=np.sqrt(sq_head[:, 1:].sum(axis=1) / K)
            if heading
            else np.full(N, math.nan),
            run_skipped=(~gnis).sum(axis=1),
            kept=kept or {},
        )


def _update(
    mean: en.Vec,
    P: en.Mat,
    z: en.Vec,
    sensor: MeasurementModel,
    R: en.Mat,
    angular: tuple[bool, ...],
) -> tuple[en.Vec, en.Mat, en.Entry, en.Mask]:
    """The EKF update of a batch (SPEC): Joseph form, gain from a Cholesky solve.

    Returns the posterior (the prior kept where the update is skipped: the
    estimate on the landmark, S not positive definite), the NIS and the mask of
    runs where the update was applied.
    """
    n = len(mean)
    sing = sensor.singular_entries(mean)
    z_hat = sensor.h_entries(mean)
    H = sensor.H_entries(mean)
    m = len(z_hat)
    nu = [en.sub(zi, hi) for zi, hi in zip(z, z_hat, strict=True)]
    nu = [wrap(np.asarray(v)) if a else v for v, a in zip(nu, sensor.angular, strict=True)]
    PHt = en.matmul(P, en.transpose(H))  # (n, m)
    Sm: en.Mat = [[0.0] * m for _ in range(m)]
    for a in range(m):
        for b in range(a, m):
            Sm[a][b] = Sm[b][a] = en.add(en.dot(H[a], [PHt[r][b] for r in range(n)]), R[a][b])
    L, ok = en.cholesky(Sm)
    ok = en.both(ok, np.logical_not(sing))
    K = [en.backward(L, en.forward(L, PHt[r])) for r in range(n)]  # K[r][j]
    y = en.forward(L, nu)
    nis = en.dot(y, y)
    new_mean = [en.add(mean[r], en.dot(K[r], nu)) for r in range(n)]
    new_mean = [wrap(np.asarray(v)) if a else v for v, a in zip(new_mean, angular, strict=True)]
    A: en.Mat = [
        [
            en.sub(1.0 if r == c else 0.0, en.dot(K[r], [H[j][c] for j in range(m)]))
            for c in range(n)
        ]
        for r in range(n)
    ]
    P_new = en.madd(en.congruence(A, P), en.congruence(K, R))
    if isinstance(ok, bool | np.bool_):
        if not ok:
            return mean, P, nis, ok
        return new_mean, P_new, nis, ok
    out_mean = [en.select(ok, a, b) for a, b in zip(new_mean, mean, strict=True)]
    out_P: en.Mat = [[0.0] * n for _ in range(n)]
    for a in range(n):
        for b in range(a, n):
            out_P[a][b] = out_P[b][a] = en.select(ok, P_new[a][b], P[a][b])
    return out_mean, out_P, nis, ok

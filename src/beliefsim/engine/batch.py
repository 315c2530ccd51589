"""One chunk of Monte Carlo runs, advanced together step by step (numpy path).

For a chunk of per-run seeds: every run's noise is drawn from its own streams
(``engine.draws``), then truth, sensors and filter of all runs advance together,
time-major, with matrices held one array per entry (``beliefsim.entries``).
Nothing per step is kept for every run unless asked: the chunk returns the
statistics of ``engine.chunks``.

The filter is the EKF of the SPEC (``filters.ekf.update_entries``, the function a
single run calls with floats; on linear models it is the KF, and its covariance,
which then does not depend on the data, is computed once for the whole chunk).
Results equal the one-run path (bit for bit where numpy's vector sin/cos equal the
scalar ones, as on a CPU without AVX-512): tests hold run i of a chunk to
``beliefsim run --seed seeds[i]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.engine.chunks import BLOCK, ChunkStats, block_sums
from beliefsim.engine.draws import _WORKSPACE, Draws, Workspace, draw_chunk
from beliefsim.errors import ModelError
from beliefsim.filters.ekf import update_entries
from beliefsim.gaussian import noise_factor
from beliefsim.metrics import PIVOT_RTOL, chi2_quantile
from beliefsim.models.base import MeasurementModel
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import schedule

Array = NDArray[np.float64]

#: NEES is undefined where a pivot of P = L D L^T is not above this times max diag(P).
NEES_RTOL = PIVOT_RTOL


#: Filters the batched engine runs (KF == EKF on linear models).
BATCH_FILTERS = ("kf", "ekf")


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
class TruthChunk:
    """Truth x (K + 1, n, N) and measurements z[j] (M_j, m, N) of a chunk; the schedule
    (a step per row: a landmark sensor has a row per report and landmark, in landmark
    order), and for a sensor with max_range which runs saw each row (None: all)."""

    x: Array
    z: tuple[Array, ...]
    steps: tuple[NDArray[np.int64], ...]
    seen: tuple[NDArray[np.bool_] | None, ...] = ()

    def row(
        self, models: tuple[tuple[MeasurementModel, ...], ...], j: int, i: int
    ) -> tuple[MeasurementModel, NDArray[np.bool_] | None]:
        """Row i of sensor j: the filter's model of its landmark, and which runs saw it
        (None: every run)."""
        vis = self.seen[j] if self.seen else None
        return models[j][i % len(models[j])], None if vis is None else vis[i]

    @staticmethod
    def kept(
        seen: NDArray[np.bool_] | None, nis: en.Entry, bound: float
    ) -> NDArray[np.bool_] | None:
        """Which runs keep a row's update: those that saw its landmark and whose NIS is
        not above the sensor's gate (as the runner rejects: NaN is not above); None:
        every run."""
        if bound == math.inf:
            return seen
        within = np.logical_not(np.asarray(nis) > bound)
        return within if seen is None else np.logical_and(seen, within)


def gate_bounds(scenario: Scenario) -> list[float]:
    """Each sensor's chi-square gate on the NIS (inf: no gate), as the runner's."""
    return [
        math.inf if s.gate is None else chi2_quantile(s.gate, len(s.measurement_names))
        for s in scenario.sensors
    ]


def simulate_chunk(scenario: Scenario, draws: Draws, work: Workspace | None = None) -> TruthChunk:
    """Truth and measurements of a chunk (sim.truth for many runs at once)."""
    K = scenario.steps
    motion = scenario.truth_motion()
    n, nw = motion.n, motion.nw
    N = draws.e0.shape[1]
    L0 = en.const_mat(noise_factor(scenario.initial_covariance()))
    Lw = en.const_mat(noise_factor(motion.noise_cov))
    us = [tuple(map(float, row)) for row in scenario.controls().tolist()]  # inputs per step
    X = work.get("x", (K + 1, n, N)) if work is not None else np.empty((K + 1, n, N))
    # x_0 = state + L0 e (one-run: state + L0 @ e)
    x: en.Vec = [
        en.add(float(m0), en.dot(L0[i], list(draws.e0)))
        for i, m0 in enumerate(scenario.initial_mean().tolist())
    ]
    for i in range(n):
        X[0, i] = x[i]
    for k in range(1, K + 1):
        w = en.matvec(Lw, [draws.w[k - 1, c] for c in range(nw)])
        x = motion.f_entries(x, us[k - 1], w)
        for i in range(n):
            X[k, i] = x[i]
    zs: list[Array] = []
    steps = []
    seen: list[NDArray[np.bool_] | None] = []
    for spec, models, e in zip(scenario.sensors, scenario.truth_models(), draws.z, strict=True):
        ks = schedule(K, spec.every)
        L = len(models)
        Lz = en.const_mat(noise_factor(models[0].noise_cov))
        shape = (len(ks) * L, models[0].m, N)
        Z = work.get(f"zt{len(zs)}", shape) if work is not None else np.empty(shape)
        vis = None if spec.max_range is None else np.empty((len(ks) * L, N), dtype=bool)
        for i, k in enumerate(ks.tolist()):
            for li, model in enumerate(models):
                row = i * L + li
                noise = en.matvec(Lz, list(e[row]))
                z = [en.add(h, v) for h, v in zip(model.h_entries(list(X[k])), noise, strict=True)]
                for c, a in enumerate(model.angular):
                    Z[row, c] = wrap(np.asarray(z[c])) if a else z[c]
                if vis is not None:
                    mx, my = spec.landmarks[li]
                    vis[row] = np.hypot(mx - X[k, 0], my - X[k, 1]) <= spec.max_range
        zs.append(Z)
        steps.append(np.repeat(ks, L))
        seen.append(vis)
    return TruthChunk(x=X, z=tuple(zs), steps=tuple(steps), seen=tuple(seen))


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
    models = scenario.filter_models()
    n = motion.n
    N = truth.x.shape[2]
    heading = scenario.pose
    angular = motion.angular
    mean: en.Vec = [float(v) for v in scenario.initial_mean()]
    P: en.Mat = en.const_mat(scenario.initial_covariance())
    us = [tuple(map(float, row)) for row in scenario.controls().tolist()]  # inputs per step
    gates = gate_bounds(scenario)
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
            nees_count[:, k] = block_sums(ok.astype(np.int64), nb)
        nees_sum[:, k] = block_sums(nees_z, nb)
        sq_pos = np.asarray(err[0] * err[0] + err[1] * err[1])
        sq_pos_sum[:, k] = block_sums(np.array(_full(sq_pos, N)), nb)
        sq_h = np.asarray(err[2] * err[2]) if heading else None
        if sq_h is not None:
            sq_head_sum[:, k] = block_sums(np.array(_full(sq_h, N)), nb)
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
            mean, P = motion.moments_entries(mean, P, us[k - 1])
            for j, i in due.get(k, ()):
                z = list(truth.z[j][i])
                sensor, seen_i = truth.row(models, j, i)
                prior = (mean, P)
                mean, P, nis, ok = update_entries(mean, P, z, sensor, angular)
                use = truth.kept(seen_i, nis, gates[j])
                if use is not None:  # out of range, or rejected by the gate: the prior
                    mean = [en.select(use, a, b) for a, b in zip(mean, prior[0], strict=True)]
                    P = [[en.select(use, a, b) for a, b in zip(ra, rb, strict=True)]
                         for ra, rb in zip(P, prior[1], strict=True)]  # fmt: skip
                    ok = np.logical_and(ok, use)
                nis_full = np.array(_full(en.select(ok, nis, math.nan), N))
                good = ~np.isnan(nis_full)
                nis_z = np.where(good, nis_full, 0.0)
                nis_sum[:, u_idx] = block_sums(nis_z, nb)
                nis_count[:, u_idx] = block_sums(good.astype(np.int64), nb)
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

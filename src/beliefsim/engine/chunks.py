"""The statistics of a chunk of Monte Carlo runs, formed the same way by every path.

Per-step sums over fixed blocks of BLOCK consecutive runs (added in block order,
so any chunking that cuts at block boundaries gives the same bytes) and per-run
statistics (mean NEES, mean NIS, RMSE, skipped updates). ``stats_from_runs``
turns per-run arrays into them (the one-run path, the batched UKF);
``run_chunk_onerun`` runs a chunk through ``beliefsim run``, run by run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import update_slots

Array = NDArray[np.float64]

#: Runs per statistics block: per-step sums are formed over these fixed blocks
#: of consecutive runs and added in block order, so any chunking that cuts at
#: block boundaries gives the same bytes.
BLOCK = 1024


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
    # SLAM: per-step block sums (MAP_SERIES: (blocks, K + 1)) and per-run values (N,)
    series: dict[str, Array] = field(default_factory=dict)
    runs_extra: dict[str, Array] = field(default_factory=dict)


#: The per-step sums a SLAM batch adds: the whole state's NEES, the runs where it is
#: defined, their dofs, the placed landmarks' squared errors and how many are placed.
MAP_SERIES = ("map_nees_sum", "map_nees_count", "map_dof_sum", "map_sq_sum", "map_placed_sum")


def map_stats(
    nees_map: Array, dof: NDArray[np.int64], sq: Array, placed: NDArray[np.int64]
) -> tuple[dict[str, Array], dict[str, Array]]:
    """ChunkStats.series and .runs_extra of a chunk's per-run, per-step map numbers (N, K+1):
    block sums of each, and per run its time-averaged NEES per dof (k = 1..K, where
    defined) and its map RMSE at the end."""
    N = len(nees_map)
    starts = np.arange(0, N, BLOCK)
    good = np.isfinite(nees_map)
    z = np.where(good, nees_map, 0.0)
    d = np.where(good, dof, 0)
    per_dof = np.where(good, z / np.maximum(dof, 1), 0.0)[:, 1:]
    cnt = good[:, 1:].sum(axis=1)
    parts = (z, good.astype(np.int64), d, sq, placed)
    series = {
        name: np.add.reduceat(a, starts, axis=0) if N else np.zeros((0, nees_map.shape[1]))
        for name, a in zip(MAP_SERIES, parts, strict=True)
    }
    with np.errstate(invalid="ignore", divide="ignore"):
        extra = {
            "run_mean_nees_map_per_dof": np.where(cnt > 0, per_dof.sum(axis=1) / cnt, math.nan),
            "run_map_rmse": np.where(
                placed[:, -1] > 0, np.sqrt(sq[:, -1] / np.maximum(placed[:, -1], 1)), math.nan
            ),
        }
    return series, extra


def block_sums(x: Array, n_blocks: int) -> Array:
    """Sums of x (N,) over consecutive blocks of BLOCK runs (the last may be short)."""
    starts = np.arange(0, len(x), BLOCK)
    out: Array = np.add.reduceat(x, starts) if len(x) else np.zeros(0)
    assert len(out) == n_blocks
    return out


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
    heading = scenario.pose
    slot_k, slot_j, slot_l = update_slots(scenario)
    width = 1 + max([len(s.landmarks) for s in scenario.sensors] + [1])
    key = (slot_k * len(scenario.sensors) + slot_j) * width + slot_l + 1  # ascending
    slam = scenario.slam_sensor is not None
    per = PerRun.empty(len(seeds), K, len(slot_k), len(scenario.state_names), keep, slam)
    nees, nis, sq_pos, sq_head, kept = per.nees, per.nis, per.sq_pos, per.sq_head, per.kept
    assoc: dict[str, list[int]] = {}  # an unknown association: each run's counts
    unlabelled = [j for j, s in enumerate(scenario.sensors) if s.association != "known"]
    for r, seed in enumerate(seeds.tolist()):
        rec = run(scenario.with_seed(int(seed)))
        ends = rec.step_end()
        err = errors(rec)[ends]
        nees[r] = rec.nees[ends]
        up = rec.updates()  # each in its slot (a landmark out of view leaves one empty)
        lm = rec.landmark[up]
        if unlabelled and rec.true_landmark is not None:
            # an unknown association: a measurement's slot is its true landmark's, and a
            # false report (no true landmark) has none: its NIS is left out of the ANIS
            mine = np.isin(rec.sensor[up], unlabelled)
            truly = rec.true_landmark[up]
            real = ~mine | (truly >= 0)
            up, lm = up[real], np.where(mine, truly, lm)[real]
        at = (rec.k[up] * len(scenario.sensors) + rec.sensor[up]) * width + lm + 1
        nis[r, np.searchsorted(key, at)] = rec.nis[up]
        sq_pos[r] = err[:, 0] ** 2 + err[:, 1] ** 2
        if heading:
            sq_head[r] = err[:, 2] ** 2
        if keep:
            kept["mean"][r] = rec.mean[ends]
            kept["cov"][r] = rec.cov[ends]
            kept["truth"][r] = rec.truth[ends]
        if per.map is not None:
            _map_of_record(rec, ends, [a[r] for a in per.map])
        if unlabelled:
            from beliefsim.record.association import association_counts

            for name, count in association_counts(rec).items():
                assoc.setdefault(f"run_association_{name}", []).append(count)
    out = per.stats(seeds, first_run, heading)
    out.runs_extra |= {key: np.array(v, dtype=np.int64) for key, v in assoc.items()}
    return out


def _map_of_record(rec: Any, ends: NDArray[np.intp], out: list[Array]) -> None:
    """A SLAM record's map numbers at each step's end (the map as of the last update at or
    before it): its whole-state NEES, dof, squared map error and landmarks placed."""
    mp = rec.slam
    assert mp is not None and mp.truth is not None
    out[0][:] = mp.nees_map[ends]
    placed = (mp.created[None, :] >= 0) & (mp.created[None, :] <= ends[:, None])  # (K+1, L)
    out[1][:] = len(rec.state_names) + 2 * placed.sum(axis=1)
    t = np.searchsorted(mp.trace_k, rec.k[ends], side="right") - 1
    err = mp.trace_mean[np.maximum(t, 0)] - mp.truth[None]  # (K+1, L, 2)
    sq = np.where(placed, np.sum(err * err, axis=2), 0.0)
    out[2][:] = np.where(t >= 0, np.nansum(sq, axis=1), 0.0)
    out[3][:] = placed.sum(axis=1)


@dataclass(eq=False)
class PerRun:
    """Each run's NEES (N, K+1), NIS (N, U) and squared errors (N, K+1), and with
    --keep-runs its means, covariances and truth: what stats_from_runs sums."""

    nees: Array
    nis: Array
    sq_pos: Array
    sq_head: Array
    kept: dict[str, Array]
    #: SLAM: the whole state's NEES, its dof, the map's squared error and landmarks placed
    map: tuple[Array, NDArray[np.int64], Array, NDArray[np.int64]] | None = None

    @classmethod
    def empty(cls, N: int, K: int, U: int, n: int, keep: bool, slam: bool = False) -> PerRun:
        kept: dict[str, Array] = {}
        if keep:
            kept = {
                "mean": np.empty((N, K + 1, n)),
                "cov": np.empty((N, K + 1, n, n)),
                "truth": np.empty((N, K + 1, n)),
            }
        nees, nis = np.full((N, K + 1), math.nan), np.full((N, U), math.nan)
        mp = None
        if slam:
            ints = np.zeros((N, K + 1), dtype=np.int64)
            mp = (np.full((N, K + 1), math.nan), ints, np.zeros((N, K + 1)), ints.copy())
        return cls(nees, nis, np.zeros((N, K + 1)), np.zeros((N, K + 1)), kept, mp)

    def stats(self, seeds: NDArray[np.uint64], first_run: int, heading: bool) -> ChunkStats:
        if self.kept:
            self.kept["nees"], self.kept["nis"] = self.nees, self.nis
        K = self.nees.shape[1] - 1
        out = stats_from_runs(
            seeds, first_run, K, heading, self.nees, self.nis, self.sq_pos, self.sq_head,
            self.kept,
        )  # fmt: skip
        if self.map is not None:
            out.series, out.runs_extra = map_stats(*self.map)
        return out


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

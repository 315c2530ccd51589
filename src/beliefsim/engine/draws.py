"""Each run's noise from its own streams, for a chunk of runs (time-major or per run).

The standard normals of run i are drawn exactly as ``beliefsim run --seed``
draws them (``sim.streams``; blocks in time order), BLOCK runs at a time into a
reused staging buffer, then copied into place: page faults and cache misses
stay off the hot path.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.engine.chunks import BLOCK
from beliefsim.engine.seeding import StreamFactory, pcg64_states
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.truth import schedule

Array = NDArray[np.float64]

#: Threads that draw a chunk's normals (each run's own streams, so the same numbers
#: whatever the count); the compiled filter then uses every core.
DRAW_THREADS = min(2, os.cpu_count() or 1)


def _into_time_major(a: Array, out: Array, runs_per_copy: int = 256) -> None:
    """out (T, c, b) <- a (b, T, c), copied a few hundred runs at a time (cache friendly)."""
    for r0 in range(0, a.shape[0], runs_per_copy):
        out[..., r0 : r0 + runs_per_copy] = a[r0 : r0 + runs_per_copy].transpose(1, 2, 0)


@dataclass(frozen=True, eq=False)
class Draws:
    """The standard normals of a chunk, time-major: e0 (n, N), w (K, nw, N), z[j] (M_j, m, N)."""

    e0: Array
    w: Array
    z: tuple[Array, ...]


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
    # a sensor's draws per report: one measurement's worth per landmark (one-run's order)
    counts = [len(schedule(K, s.every)) * max(1, len(s.landmarks)) for s in scenario.sensors]
    new = work.get if work is not None else (lambda _name, shape: np.empty(shape))
    if layout != "time":
        raise ValueError(f"draw_chunk: layout is 'time' (time-major), got {layout!r}")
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

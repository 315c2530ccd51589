"""The run's random streams, all derived from its one seed (SPEC, "Timeline").

``SeedSequence(seed).spawn(3 + n_sensors)`` gives, in this order:
    0: process noise (the truth's w_k)
    1: the filter's own sampling (a particle filter; unused by KF/EKF)
    2: the initial-state draw x_0 ~ N(initial.state, initial.cov)
    3 + j: measurement noise of sensor j
and each sensor's child spawns two more, drawn only by an imperfect sensor (SPEC, "Build
the map"): (3 + j, 0) which landmarks it detects, (3 + j, 1) its false reports. So a
sensor's noise draws stay what they are whether or not it misses or reports clutter.
The order is fixed so the truth and measurements of a seed are the same whichever
filter runs, and adding a sensor does not change the streams of the others.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Streams:
    """Independent ``numpy.random.Generator``s of one run."""

    process: np.random.Generator
    filter: np.random.Generator
    initial: np.random.Generator
    sensors: tuple[np.random.Generator, ...]
    #: sensor j's detection draws and its clutter draws
    detection: tuple[np.random.Generator, ...] = ()
    clutter: tuple[np.random.Generator, ...] = ()


def make_streams(seed: int, n_sensors: int) -> Streams:
    """The streams of a run with ``seed`` and ``n_sensors`` sensors."""
    children = np.random.SeedSequence(seed).spawn(3 + n_sensors)
    gens = [np.random.Generator(np.random.PCG64(c)) for c in children]
    kids = [c.spawn(2) for c in children[3:]]
    return Streams(
        process=gens[0],
        filter=gens[1],
        initial=gens[2],
        sensors=tuple(gens[3:]),
        detection=tuple(np.random.Generator(np.random.PCG64(k[0])) for k in kids),
        clutter=tuple(np.random.Generator(np.random.PCG64(k[1])) for k in kids),
    )

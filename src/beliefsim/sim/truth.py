"""Truth and measurements of one run (SPEC, "Timeline").

    k = 0:      x_0 ~ N(initial.state, initial.cov)
    k = 1..K:   x_k = f(x_{k-1}, u_k, w_k),  w_k = L_w e_k, e_k ~ N(0, I) from the process stream
    sensor j:   at every k with k % every_j == 0, z_k = h_j(x_k) + L_j e from its own stream

Normals are drawn in blocks in time order; a block of K draws equals K single
draws from the same generator, so a live session (``drive``) that draws step by
step gets the same numbers. Nothing here knows about filters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim.gaussian import noise_factor
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.finite import require_finite, step_failed
from beliefsim.sim.streams import Streams, make_streams

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SensorTrack:
    """The measurements of one sensor: steps (M,), z (M, m), and the noise realised (M, m)."""

    steps: NDArray[np.int64]
    z: Array
    noise: Array


@dataclass(frozen=True, eq=False)
class Simulation:
    """The truth of one run: controls u_k (K, 2) for k = 1..K, states (K + 1, n), w (K, nw)."""

    controls: Array
    states: Array
    process_noise: Array
    sensors: tuple[SensorTrack, ...]


def schedule(steps: int, every: int) -> NDArray[np.int64]:
    """The steps k in 1..steps with k % every == 0: when a sensor reports."""
    return np.arange(every, steps + 1, every, dtype=np.int64)


def simulate(scenario: Scenario, streams: Streams | None = None) -> Simulation:
    """Truth and measurements of ``scenario`` from its seed (or the given streams)."""
    if streams is None:
        streams = make_streams(scenario.seed, len(scenario.sensors))
    motion = scenario.truth_motion()
    K = scenario.steps
    n = motion.n
    controls = np.tile(np.array(scenario.control, dtype=np.float64), (K, 1))

    x0 = np.array(scenario.initial_state) + noise_factor(np.array(scenario.initial_cov)) @ (
        streams.initial.standard_normal(n)
    )
    w = streams.process.standard_normal((K, motion.nw)) @ noise_factor(motion.noise_cov).T
    states = np.empty((K + 1, n))
    states[0] = x0
    x = x0
    steps = np.arange(K + 1)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(1, K + 1):
            try:
                x = motion.f(x, controls[k - 1], w[k - 1])
            except (ArithmeticError, ValueError) as err:
                raise step_failed(k, "the truth's motion", err) from None
            states[k] = x
    require_finite(states, steps, "the true state", motion.state_names)

    tracks: list[SensorTrack] = []
    for spec, model, rng in zip(
        scenario.sensors, scenario.truth_sensors(), streams.sensors, strict=True
    ):
        ks = schedule(K, spec.every)
        noise = rng.standard_normal((len(ks), model.m)) @ noise_factor(model.noise_cov).T
        with np.errstate(over="ignore", invalid="ignore"):
            z = model.measure(states[ks], noise)
        require_finite(z, ks, f"sensor {len(tracks)}'s measurement", model.names)
        tracks.append(SensorTrack(steps=ks, z=z, noise=noise))
    return Simulation(controls=controls, states=states, process_noise=w, sensors=tuple(tracks))

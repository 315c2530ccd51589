"""Truth and measurements of one run (SPEC, "Timeline").

    k = 0:      x_0 ~ N(initial.state, initial.cov)
    k = 1..K:   x_k = f(x_{k-1}, u_k, w_k),  w_k = L_w e_k, e_k ~ N(0, I) from the process stream
    sensor j:   at every k with k % every_j == 0, for each of its landmarks l (a linear
                sensor: one), z = h_jl(x_k) + L_j e from its own stream; a landmark
                beyond max_range of x_k (or outside field_of_view) is not seen (its draw
                is made all the same, so what one landmark reads never depends on
                whether another is in view); an imperfect sensor misses each landmark in
                view with probability 1 - detection (a uniform per report and landmark
                from its detection stream) and adds Poisson(clutter) false reports, drawn
                report by report from its clutter stream, after the landmarks' (sim/
                streams.py: neither stream moves the noise's draws)

Normals are drawn in blocks in time order; a block of K draws equals K single
draws from the same generator, so a live session (``drive``) that draws step by
step gets the same numbers. Nothing here knows about filters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap
from beliefsim.gaussian import noise_factor
from beliefsim.models.base import MeasurementModel
from beliefsim.scenarios.values import Scenario, SensorSpec
from beliefsim.sim.finite import require_finite, step_failed
from beliefsim.sim.streams import Streams, make_streams

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SensorTrack:
    """The measurements of one sensor, in time then landmark order: steps (M,), landmark
    (M,) (0 for a linear sensor), z (M, m), and the noise realised (M, m)."""

    steps: NDArray[np.int64]
    z: Array
    noise: Array
    landmark: NDArray[np.int64]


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


def update_slots(scenario: Scenario) -> tuple[NDArray[np.int64], ...]:
    """Every update a run of ``scenario`` can have, in event order (by k, then sensor,
    then landmark): (k, sensor, landmark) arrays, landmark -1 for a linear sensor. A
    landmark out of view leaves its slot empty (Monte Carlo counts it as no update)."""
    K = scenario.steps
    parts = []
    for j, s in enumerate(scenario.sensors):
        ks = schedule(K, s.every)
        L = max(1, len(s.landmarks))
        lm = np.tile(np.arange(L) if s.is_landmark else np.array([-1]), len(ks))
        parts.append((np.repeat(ks, L), np.full(len(ks) * L, j), lm))
    if not parts:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    ks_, js, ls = (np.concatenate([p[c] for p in parts]).astype(np.int64) for c in range(3))
    order = np.lexsort((ls, js, ks_))
    return ks_[order], js[order], ls[order]


def simulate(scenario: Scenario, streams: Streams | None = None) -> Simulation:
    """Truth and measurements of ``scenario`` from its seed (or the given streams)."""
    if streams is None:
        streams = make_streams(scenario.seed, len(scenario.sensors))
    motion = scenario.truth_motion()
    K = scenario.steps
    n = motion.n
    controls = scenario.controls()

    x0 = scenario.initial_mean() + noise_factor(scenario.initial_covariance()) @ (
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
    for j, (spec, models, rng) in enumerate(
        zip(scenario.sensors, scenario.truth_models(), streams.sensors, strict=True)
    ):
        ks = schedule(K, spec.every)
        L, m = len(models), models[0].m
        e = rng.standard_normal((len(ks) * L, m))
        noise = (e @ noise_factor(models[0].noise_cov).T).reshape(len(ks), L, m)
        detect, clutter = imperfections(spec, streams, j, len(ks), L)
        with np.errstate(over="ignore", invalid="ignore"):
            tracks.append(sensor_track(spec, models, ks, states[ks], noise, detect, clutter))
        require_finite(tracks[-1].z, tracks[-1].steps, f"sensor {j}'s measurement",
                       models[0].names)  # fmt: skip
    return Simulation(controls=controls, states=states, process_noise=w, sensors=tuple(tracks))


def in_view(spec: SensorSpec, x: Array) -> NDArray[np.bool_]:
    """Which of the sensor's landmarks the states x (R, n) see, (R, L): all, or those
    within max_range of the true position and within field_of_view of its heading."""
    L = max(1, len(spec.landmarks))
    out = np.ones((len(x), L), dtype=bool)
    if spec.max_range is None and spec.field_of_view is None:
        return out
    M = np.array(spec.landmarks, dtype=np.float64)
    dx, dy = M[None, :, 0] - x[:, None, 0], M[None, :, 1] - x[:, None, 1]
    if spec.max_range is not None:
        out &= np.hypot(dx, dy) <= spec.max_range
    if spec.field_of_view is not None:
        lo, hi = spec.field_of_view
        b = wrap(np.arctan2(dy, dx) - x[:, None, 2])
        out &= (b >= lo) & (b <= hi)
    return out


def imperfections(
    spec: SensorSpec, streams: Streams, j: int, reports: int, L: int
) -> tuple[NDArray[np.bool_] | None, list[Array] | None]:
    """Sensor j's detections (reports, L) and false reports (one (c, m) array per
    report), or None where it is perfect in that respect: a block of R reports' draws is
    R single reports' (a live session draws one report at a time)."""
    detect = None
    if spec.detection < 1.0:
        detect = streams.detection[j].random((reports, L)) < spec.detection
    clutter = None
    if spec.clutter > 0.0:
        clutter = [false_reports(spec, streams.clutter[j]) for _ in range(reports)]
    return detect, clutter


def false_reports(spec: SensorSpec, rng: np.random.Generator) -> Array:
    """One report's clutter: Poisson(clutter) of them, each uniform over what the sensor
    sees: range in [0, max_range], bearing in field_of_view or (-pi, pi]."""
    c = int(rng.poisson(spec.clutter))
    cols = []
    for name in spec.measurement_names:
        if name == "range":
            cols.append(rng.uniform(0.0, float(spec.max_range or 0.0), c))
        else:
            lo, hi = spec.field_of_view or (-math.pi, math.pi)
            cols.append(rng.uniform(lo, hi, c))
    return np.stack(cols, axis=1) if cols else np.zeros((c, 0))


def sensor_track(
    spec: SensorSpec,
    models: tuple[MeasurementModel, ...],
    ks: NDArray[np.int64],
    x: Array,
    noise: Array,
    detect: NDArray[np.bool_] | None = None,
    clutter: list[Array] | None = None,
) -> SensorTrack:
    """What a sensor reports at steps ks from the true states x (R, n), given its noise
    (R, L, m) drawn for every landmark: one measurement per landmark in view (and
    detected), then the report's false ones (landmark -1, noise zero)."""
    seen = in_view(spec, x)
    if detect is not None:
        seen &= detect
    z = np.empty(noise.shape)
    for i, model in enumerate(models):
        z[:, i] = model.measure(x, noise[:, i])
    r, c = np.nonzero(seen)  # row-major: time order, then landmark order
    if clutter is None:
        return SensorTrack(steps=ks[r], z=z[r, c], noise=noise[r, c],
                           landmark=c.astype(np.int64))  # fmt: skip
    m = noise.shape[2]
    per = np.bincount(r, minlength=len(ks))
    real = np.split(np.arange(len(r)), np.cumsum(per)[:-1])
    steps, zs, ns, lms = [], [], [], []
    for i, rows in enumerate(real):
        false = clutter[i]
        steps.append(np.full(len(rows) + len(false), ks[i], dtype=np.int64))
        zs += [z[r[rows], c[rows]], false]
        ns += [noise[r[rows], c[rows]], np.zeros((len(false), m))]
        lms += [c[rows].astype(np.int64), np.full(len(false), -1, dtype=np.int64)]
    return SensorTrack(
        steps=np.concatenate(steps or [np.zeros(0, np.int64)]),
        z=np.concatenate(zs or [np.zeros((0, m))]),
        noise=np.concatenate(ns or [np.zeros((0, m))]),
        landmark=np.concatenate(lms or [np.zeros(0, np.int64)]),
    )


def out_of_reach(scenario: Scenario) -> list[str]:
    """One warning per landmark sensor whose ``max_range`` no landmark is ever within, on
    the truth of the scenario's seed (or its data's truth) at the steps it reports: such
    a sensor never reports (``beliefsim validate``; a run would say ``0/0 updates``)."""
    spec_of = [s for s in scenario.sensors if s.max_range is not None and s.landmarks]
    if not spec_of:
        return []
    if scenario.data is not None:
        if scenario.data.truth_x is None:
            return []
        path, due = scenario.data.truth_x[:, :2], None
    else:
        path, due = simulate(scenario).states[:, :2], True
    out = []
    for i, s in enumerate(scenario.sensors):
        if s.max_range is None or not s.landmarks:
            continue
        at = path[schedule(scenario.steps, s.every)] if due else path
        if not len(at):
            continue
        lm = np.asarray(s.landmarks, dtype=np.float64)
        d = np.hypot(at[:, None, 0] - lm[None, :, 0], at[:, None, 1] - lm[None, :, 1])
        nearest = float(d.min())
        if nearest > s.max_range:
            out.append(
                f"sensors[{i}].max_range: {s.max_range:g} m, but no landmark comes closer "
                f"than {nearest:.3g} m to the robot when the sensor reports (seed "
                f"{scenario.seed}): it never reports"
            )
    return out

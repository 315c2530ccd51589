"""A live session: the truth and the filter advanced one step at a time with controls
chosen as it goes (``beliefsim drive``).

The random draws come from the run's streams exactly as in ``beliefsim run``: a
block of K draws equals K single draws from the same generator, so a session
whose controls never change reproduces ``beliefsim run`` with the same seed and
number of steps, bit for bit. The filter advances with the truth, one step at a
time (the runner's FilterRun: it never runs twice over a step), and the record is
laid out by the runner, so a driven session is an ordinary run record (its
steps.csv holds the controls actually applied).
"""

from __future__ import annotations

import numpy as np

from beliefsim.filters import registry
from beliefsim.gaussian import noise_factor
from beliefsim.record.model import RunRecord
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.finite import step_failed
from beliefsim.sim.runner import filter_run
from beliefsim.sim.streams import make_streams
from beliefsim.sim.truth import SensorTrack, Simulation, imperfections, sensor_track


class LiveSession:
    """Truth, sensors and filter of one run, stepped with controls chosen live."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.streams = make_streams(scenario.seed, len(scenario.sensors))
        self.motion = scenario.truth_motion()
        self.models = scenario.truth_models()
        n = self.motion.n
        x0 = scenario.initial_mean() + noise_factor(scenario.initial_covariance()) @ (
            self.streams.initial.standard_normal(n)
        )
        self._Lw = noise_factor(self.motion.noise_cov)
        self._Lz = [noise_factor(m[0].noise_cov) for m in self.models]
        self.states: list[np.ndarray] = [x0]
        self.controls: list[np.ndarray] = []
        self.noise: list[np.ndarray] = []
        self.tracks: list[list[SensorTrack]] = [[] for _ in self.models]
        filt = registry.make(scenario.filter.type, self.streams.filter, scenario.filter_params)
        self.filter = filter_run(scenario, filt)

    @property
    def k(self) -> int:
        return len(self.controls)

    def step(self, *inputs: float) -> None:
        """Advance the truth one step with the motion model's inputs (wheel rates u_r,
        u_l; none for a model without inputs), and measure when due."""
        u = np.array([float(v) for v in inputs])
        w = self.streams.process.standard_normal((1, self.motion.nw)) @ self._Lw.T
        x = self.motion.f(self.states[-1], u, w[0])
        self.controls.append(u)
        self.noise.append(w[0])
        self.states.append(x)
        k = self.k
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported by record
            try:
                self.filter.predict(k, u)
                for j, (spec, models) in enumerate(
                    zip(self.scenario.sensors, self.models, strict=True)
                ):
                    if k % spec.every == 0:  # the draws of simulate(), one report at a time
                        L, m = len(models), models[0].m
                        e = self.streams.sensors[j].standard_normal((L, m))
                        noise = (e @ self._Lz[j].T).reshape(1, L, m)
                        detect, clutter = imperfections(spec, self.streams, j, 1, L)
                        track = sensor_track(spec, models, np.array([k]), x[None, :], noise,
                                             detect, clutter)  # fmt: skip
                        self.tracks[j].append(track)
                        self.filter.report(k, j, track.z, track.landmark)
            except (ArithmeticError, ValueError) as err:
                raise step_failed(k, f"the {self.scenario.filter.type} filter", err) from None

    def record(self) -> RunRecord:
        """The run record of the session so far (laid out by the runner; nothing re-run)."""
        if self.k == 0:
            self.step(*self.scenario.control)  # a record needs one step
        sc = self.scenario.with_controls(np.array(self.controls))
        tracks = tuple(
            SensorTrack(
                steps=np.concatenate([t.steps for t in ts] or [np.zeros(0, np.int64)]),
                z=np.concatenate([t.z for t in ts] or [np.zeros((0, ms[0].m))]),
                noise=np.concatenate([t.noise for t in ts] or [np.zeros((0, ms[0].m))]),
                landmark=np.concatenate([t.landmark for t in ts] or [np.zeros(0, np.int64)]),
            )
            for ts, ms in zip(self.tracks, self.models, strict=True)
        )
        sim = Simulation(
            controls=np.array(self.controls),
            states=np.array(self.states),
            process_noise=np.array(self.noise),
            sensors=tracks,
        )
        return self.filter.record(sc, sim)

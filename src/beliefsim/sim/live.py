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

from dataclasses import replace

import numpy as np

from beliefsim.filters import registry
from beliefsim.gaussian import noise_factor
from beliefsim.record.model import RunRecord
from beliefsim.scenarios.values import Scenario
from beliefsim.sim.finite import step_failed
from beliefsim.sim.runner import FilterRun
from beliefsim.sim.streams import make_streams
from beliefsim.sim.truth import SensorTrack, Simulation


class LiveSession:
    """Truth, sensors and filter of one run, stepped with controls chosen live."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.streams = make_streams(scenario.seed, len(scenario.sensors))
        self.motion = scenario.truth_motion()
        self.sensors = scenario.truth_sensors()
        n = self.motion.n
        x0 = np.array(scenario.initial_state) + noise_factor(np.array(scenario.initial_cov)) @ (
            self.streams.initial.standard_normal(n)
        )
        self._Lw = noise_factor(self.motion.noise_cov)
        self._Lz = [noise_factor(s.noise_cov) for s in self.sensors]
        self.states: list[np.ndarray] = [x0]
        self.controls: list[np.ndarray] = []
        self.noise: list[np.ndarray] = []
        self.z: list[list[np.ndarray]] = [[] for _ in self.sensors]
        self.z_noise: list[list[np.ndarray]] = [[] for _ in self.sensors]
        self.z_steps: list[list[int]] = [[] for _ in self.sensors]
        filt = registry.make(scenario.filter.type, self.streams.filter, scenario.filter_params)
        self.filter = FilterRun(scenario, filt)

    @property
    def k(self) -> int:
        return len(self.controls)

    def step(self, u_r: float, u_l: float) -> None:
        """Advance the truth one step with wheel rates (u_r, u_l), and measure when due."""
        u = np.array([float(u_r), float(u_l)])
        w = self.streams.process.standard_normal((1, self.motion.nw)) @ self._Lw.T
        x = self.motion.f(self.states[-1], u, w[0])
        self.controls.append(u)
        self.noise.append(w[0])
        self.states.append(x)
        k = self.k
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported by record
            try:
                self.filter.predict(k, u)
                for j, (spec, model) in enumerate(
                    zip(self.scenario.sensors, self.sensors, strict=True)
                ):
                    if k % spec.every == 0:
                        noise = self.streams.sensors[j].standard_normal((1, model.m))
                        noise = noise @ self._Lz[j].T
                        z = model.measure(x[None, :], noise)[0]
                        self.z[j].append(z)
                        self.z_noise[j].append(noise[0])
                        self.z_steps[j].append(k)
                        self.filter.update(k, j, z)
            except (ArithmeticError, ValueError) as err:
                raise step_failed(k, f"the {self.scenario.filter.type} filter", err) from None

    def record(self) -> RunRecord:
        """The run record of the session so far (laid out by the runner; nothing re-run)."""
        K = self.k
        sc = replace(self.scenario, steps=max(K, 1))
        if K == 0:
            self.step(*self.scenario.control)  # a record needs one step
            K = 1
        tracks = tuple(
            SensorTrack(
                steps=np.array(self.z_steps[j], dtype=np.int64),
                z=np.array(self.z[j]).reshape(-1, m.m),
                noise=np.array(self.z_noise[j]).reshape(-1, m.m),
            )
            for j, m in enumerate(self.sensors)
        )
        sim = Simulation(
            controls=np.array(self.controls),
            states=np.array(self.states),
            process_noise=np.array(self.noise),
            sensors=tracks,
        )
        return self.filter.record(sc, sim)

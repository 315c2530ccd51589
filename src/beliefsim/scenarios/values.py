"""Scenario values: the frozen dataclasses a scenario file is validated into.

A ``Scenario`` is correct by construction (``scenarios.schema`` checks every
field once); it folds the configuration into the models the truth and the
filter use (``truth_motion``, ``filter_motion``, ``filter_sensors``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from beliefsim.filters import registry
from beliefsim.models import DiffDrive, LinearMotion, LinearSensor, RangeBearing
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.scenarios.checks import Matrix, Vector, seed_value

MOTION_TYPES = ("linear", "diff_drive")
SENSOR_TYPES = ("linear", "range_bearing")


@dataclass(frozen=True)
class MotionSpec:
    """``[motion]``: the truth's motion model; ``noise_cov`` is Sigma_w of the noise input."""

    type: str
    noise_cov: Matrix
    A: Matrix = ()
    B: Matrix = ()
    wheel_radius: float = 0.0
    wheelbase: float = 0.0

    @property
    def state_names(self) -> tuple[str, ...]:
        if self.type == "diff_drive":
            return ("x", "y", "theta")
        return ("x", "y") if len(self.A) == 2 else tuple(f"s{i}" for i in range(len(self.A)))

    @property
    def n(self) -> int:
        return len(self.state_names)


@dataclass(frozen=True)
class SensorSpec:
    """One ``[[sensors]]`` entry: a sensor model and its rate (``every`` steps)."""

    type: str
    every: int
    noise_cov: Matrix
    C: Matrix = ()
    names: tuple[str, ...] = ()
    landmark: Vector = ()

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return ("range", "bearing") if self.type == "range_bearing" else self.names


@dataclass(frozen=True)
class FilterSpec:
    """``[filter]``: which filter runs and its own noise model (may differ from the truth's).

    The filter uses Sigma_w = process_noise_scale * process_noise_cov and, for sensor i,
    R_i = measurement_noise_scale * measurement_noise_cov[i].
    """

    type: str
    process_noise_cov: Matrix
    measurement_noise_cov: tuple[Matrix, ...]
    process_noise_scale: float = 1.0
    measurement_noise_scale: float = 1.0
    #: the filter's own options (UKF alpha/beta/kappa, PF particles...), defaults filled in
    params: tuple[tuple[str, float], ...] = ()
    #: add the RTS smoother's estimate (smoothed.csv) to the record
    smooth: bool = False


@dataclass(frozen=True)
class Scenario:
    """A fully resolved scenario: every parameter of truth, sensors and filter, and the seed."""

    name: str
    description: str
    seed: int
    steps: int
    dt: float
    motion: MotionSpec
    control: Vector  # (u_r, u_l), rad/s
    initial_state: Vector
    initial_cov: Matrix
    sensors: tuple[SensorSpec, ...]
    filter: FilterSpec
    source: str = field(default="", compare=False)

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.motion.state_names

    @property
    def measurement_names(self) -> tuple[str, ...]:
        """Every sensor's component names, in sensor order (distinct by validation)."""
        return tuple(name for s in self.sensors for name in s.measurement_names)

    def with_seed(self, seed: int) -> Scenario:
        return replace(self, seed=seed_value(seed, "seed"))

    # -- models ------------------------------------------------------------------

    def truth_motion(self) -> MotionModel:
        """The motion model the truth follows."""
        return _motion_model(self.motion, self.dt, np.array(self.motion.noise_cov))

    def truth_sensors(self) -> tuple[MeasurementModel, ...]:
        """The sensor models the measurements come from."""
        return tuple(_sensor_model(s, self.motion, np.array(s.noise_cov)) for s in self.sensors)

    def filter_motion(self) -> MotionModel:
        """The motion model the filter assumes (its own, possibly mistuned, Sigma_w)."""
        f = self.filter
        return _motion_model(
            self.motion, self.dt, f.process_noise_scale * np.array(f.process_noise_cov)
        )

    @property
    def filter_params(self) -> dict[str, float]:
        """The filter's own options (empty for KF and EKF)."""
        return dict(self.filter.params)

    def filter_sensors(self) -> tuple[MeasurementModel, ...]:
        """The sensor models the filter assumes (its own R for each sensor)."""
        f = self.filter
        return tuple(
            _sensor_model(s, self.motion, f.measurement_noise_scale * np.array(R))
            for s, R in zip(self.sensors, f.measurement_noise_cov, strict=True)
        )

    # -- serialisation -----------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as a TOML-ready dict; ``from_dict`` of it gives it back."""
        m = self.motion
        motion: dict[str, Any] = {"type": m.type}
        if m.type == "linear":
            motion |= {"A": m.A, "B": m.B}
        else:
            motion |= {"wheel_radius": m.wheel_radius, "wheelbase": m.wheelbase}
        motion["noise_cov"] = m.noise_cov
        sensors = []
        for s in self.sensors:
            d: dict[str, Any] = {"type": s.type, "every": s.every}
            if s.type == "linear":
                d |= {"C": s.C, "names": list(s.names)}
            else:
                d["landmark"] = s.landmark
            d["noise_cov"] = s.noise_cov
            sensors.append(d)
        f = self.filter
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "steps": self.steps,
            "dt": self.dt,
            "motion": motion,
            "control": {"u_r": self.control[0], "u_l": self.control[1]},
            "initial": {"state": self.initial_state, "cov": self.initial_cov},
            "filter": {
                "type": f.type,
                "process_noise_scale": f.process_noise_scale,
                "measurement_noise_scale": f.measurement_noise_scale,
                "process_noise_cov": f.process_noise_cov,
                "measurement_noise_cov": list(f.measurement_noise_cov),
                "smooth": f.smooth,
                **{
                    k: (int(v) if registry.options(f.type)[k].kind == "int" else v)
                    for k, v in f.params
                },
            },
            "sensors": sensors,
        }


def _motion_model(m: MotionSpec, dt: float, noise_cov: np.ndarray) -> MotionModel:
    if m.type == "linear":
        return LinearMotion(np.array(m.A), np.array(m.B), dt, noise_cov, state_names=m.state_names)
    return DiffDrive(m.wheel_radius, m.wheelbase, dt, noise_cov)


def _sensor_model(s: SensorSpec, m: MotionSpec, noise_cov: np.ndarray) -> MeasurementModel:
    if s.type == "linear":
        return LinearSensor(np.array(s.C), noise_cov, names=s.names)
    return RangeBearing(np.array(s.landmark), noise_cov)

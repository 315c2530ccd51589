"""The models a scenario's specs stand for (``Scenario.truth_motion`` and the rest
fold the noise into them here)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from beliefsim.models import DiffDrive, LinearMotion
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.models.increments import Increments
from beliefsim.models.odometry import Odometry
from beliefsim.models.python import PyMotion

if TYPE_CHECKING:
    from beliefsim.scenarios.values import MotionSpec, SensorSpec


def motion_model(m: MotionSpec, dt: float, noise_cov: np.ndarray) -> MotionModel:
    if m.type == "python":
        return PyMotion(m.model, dt, noise_cov, m.names, m.angular, m.label)
    if m.type == "se2":
        return Increments(dt, noise_cov)
    if m.type == "odometry":
        return Odometry(
            dt, noise_cov, m.distance_noise, m.turn_noise, m.turn_per_metre,
            (m.floor[0], m.floor[1]),
        )  # fmt: skip
    if m.type == "linear":
        n = len(m.A)
        B = np.array(m.B, dtype=np.float64).reshape(n, -1) if m.B else np.zeros((n, 0))
        return LinearMotion(
            np.array(m.A), B, dt, noise_cov, state_names=m.state_names, per_step=m.per_step
        )
    return DiffDrive(m.wheel_radius, m.wheelbase, dt, noise_cov)


def sensor_models(
    s: SensorSpec, noise_cov: np.ndarray, bias_state: int | None, scale_state: int | None = None
) -> tuple[MeasurementModel, ...]:
    """The measurement models of sensor ``s`` (one per landmark), by its kind."""
    from beliefsim.scenarios.kinds import SENSOR_KINDS

    return SENSOR_KINDS[s.type].models(s, noise_cov, bias_state, scale_state)

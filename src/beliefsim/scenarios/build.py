"""The models a scenario's specs stand for (``Scenario.truth_motion`` and the rest
fold the noise into them here)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from beliefsim.models.base import MeasurementModel, MotionModel

if TYPE_CHECKING:
    from beliefsim.scenarios.values import MotionSpec, SensorSpec


def motion_model(m: MotionSpec, dt: float, noise_cov: np.ndarray) -> MotionModel:
    """The motion model of ``m`` over a step of ``dt``, by its kind."""
    from beliefsim.scenarios.kinds import MOTION_KINDS

    model: MotionModel = MOTION_KINDS[m.type].model(m, dt, noise_cov)
    return model


def sensor_models(
    s: SensorSpec, noise_cov: np.ndarray, bias_state: int | None, scale_state: int | None = None
) -> tuple[MeasurementModel, ...]:
    """The measurement models of sensor ``s`` (one per landmark), by its kind."""
    from beliefsim.scenarios.kinds import SENSOR_KINDS

    return SENSOR_KINDS[s.type].models(s, noise_cov, bias_state, scale_state)

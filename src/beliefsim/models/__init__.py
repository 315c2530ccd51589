"""Motion and measurement models: f or h, their Jacobians, and residuals.

Names follow the maths (SPEC): f(x, u, w), F_x, F_w; h(x), H. Every function
accepts a single state ``(n,)`` or a stack ``(..., n)`` and broadcasts over the
leading axes, so the same model serves the one-run path and a batch.
"""

from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.models.motion import DiffDrive, LinearMotion
from beliefsim.models.sensors import BearingOnly, LinearSensor, RangeBearing, RangeOnly

__all__ = [
    "BearingOnly",
    "DiffDrive",
    "LinearMotion",
    "LinearSensor",
    "MeasurementModel",
    "MotionModel",
    "RangeBearing",
    "RangeOnly",
]

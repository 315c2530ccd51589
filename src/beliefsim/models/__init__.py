"""Motion and measurement models: f or h, their Jacobians, and residuals.

Names follow the maths (SPEC): f(x, u, w), F_x, F_w; h(x), H. Every function
accepts a single state ``(n,)`` or a stack ``(..., n)`` and broadcasts over the
leading axes, so the same model serves the one-run path and a batch.

These are public (``beliefsim.models``): a filter step on your own arrays, without a
scenario:

    import numpy as np
    from beliefsim.filters import EKF, Belief
    from beliefsim.models import DiffDrive, RangeBearing

    motion = DiffDrive(wheel_radius=0.1, wheelbase=0.5, dt=0.1, noise_cov=np.diag([0.1, 0.01]))
    belief = Belief.of([0.0, 0.0, 0.0], np.diag([0.1, 0.1, 0.01]), motion.angular)
    belief, _ = EKF().predict(belief, np.array([5.0, 4.9]), motion)
    tower = RangeBearing(landmark=np.array([5.0, 1.0]), noise_cov=np.diag([0.01, 1e-4]))
    belief, info = EKF().update(belief, [5.0, 0.1], tower)

A model written in Python satisfies ``OwnMotionModel`` or ``OwnMeasurementModel`` (the
protocols every built-in model satisfies too; ``beliefsim.models.python`` says more) and
joins them through ``python_motion(mine, dt)`` and ``python_sensor(mine)``.
"""

from beliefsim.models.base import (
    MeasurementModel,
    MotionModel,
    OwnMeasurementModel,
    OwnMotionModel,
)
from beliefsim.models.motion import DiffDrive, LinearMotion
from beliefsim.models.python import python_motion, python_sensor
from beliefsim.models.sensors import BearingOnly, LinearSensor, RangeBearing, RangeOnly

__all__ = [
    "BearingOnly",
    "DiffDrive",
    "LinearMotion",
    "LinearSensor",
    "MeasurementModel",
    "MotionModel",
    "OwnMeasurementModel",
    "OwnMotionModel",
    "RangeBearing",
    "RangeOnly",
    "python_motion",
    "python_sensor",
]

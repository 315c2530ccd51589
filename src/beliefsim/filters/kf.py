"""The Kalman filter for linear models (SPEC, scenario q1).

predict: mu- = A mu + B u,            P- = A P A^T + Q,   Q = T^2 Sigma_w
update:  nu = z - C mu-, S = C P- C^T + R, K = P- C^T S^-1 (Cholesky solve),
         mu+ = mu- + K nu,  P+ = (I - K C) P- (I - K C)^T + K R K^T (Joseph form).

On a linear model the EKF's linearisation is exact, so the KF is the EKF
(``filters/ekf.py``: one implementation of the update) that accepts only linear
models: a nonlinear one is refused with the advice to use the EKF. The
independent oracle the filters are checked against is a KF written in the tests
(tests/test_filters.py), not this class.
"""

from __future__ import annotations

from beliefsim.errors import ModelError
from beliefsim.filters.base import Array, Belief, PredictInfo, UpdateInfo
from beliefsim.filters.ekf import EKF
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.models.motion import LinearMotion
from beliefsim.models.sensors import LinearSensor


class KF(EKF):
    """Linear Kalman filter; needs a LinearMotion and LinearSensor models."""

    name = "kf"

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        if not isinstance(motion, LinearMotion):
            raise ModelError(
                f"filter kf: expected a linear motion model, got {type(motion).__name__} "
                "(use the ekf)"
            )
        return super().predict(belief, u, motion)

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        if not isinstance(sensor, LinearSensor):
            raise ModelError(
                f"filter kf: expected a linear sensor, got {type(sensor).__name__} (use the ekf)"
            )
        return super().update(belief, z, sensor)

"""The Kalman filter for linear models (SPEC, scenario q1).

predict: mu- = A mu + B u,            P- = A P A^T + Q,   Q = T^2 Sigma_w
update:  nu = z - C mu-, S = C P- C^T + R, K = P- C^T S^-1 (Cholesky solve),
         mu+ = mu- + K nu,  P+ = (I - K C) P- (I - K C)^T + K R K^T (Joseph form).

It reads the matrices A, B, C of the models directly and never calls f or h, so
it is an independent implementation the EKF is checked against.
"""

from __future__ import annotations

import numpy as np

from beliefsim.errors import ModelError
from beliefsim.filters.base import Array, Belief, PredictInfo, UpdateInfo
from beliefsim.gaussian import joseph_update, kalman_gain, symmetrize_inplace
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.models.motion import LinearMotion
from beliefsim.models.sensors import LinearSensor


class KF:
    """Linear Kalman filter; needs a LinearMotion and LinearSensor models."""

    name = "kf"

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        if not isinstance(motion, LinearMotion):
            raise ModelError(
                f"filter kf: expected a linear motion model, got {type(motion).__name__} "
                "(use the ekf)"
            )
        A, B = motion.A, motion.B
        Q = motion.Q_step  # T^2 Sigma_w, computed once by the model
        mean = B.dot(u)
        if motion.A_is_identity:
            # a random walk (q1): P + Q of symmetric matrices is exactly symmetric
            mean += belief.mean
            cov = belief.cov + Q
        else:
            mean += A.dot(belief.mean)
            cov = A.dot(belief.cov).dot(A.T)
            cov += Q
            symmetrize_inplace(cov)
        return belief.evolve(mean, cov), PredictInfo(motion, belief.mean, u)

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        if not isinstance(sensor, LinearSensor):
            raise ModelError(
                f"filter kf: expected a linear sensor, got {type(sensor).__name__} (use the ekf)"
            )
        C, R = sensor.C, sensor.noise_cov
        P = belief.cov
        z_hat = C.dot(belief.mean)
        nu = z - z_hat
        HP = C.dot(P)
        S = HP.dot(C.T)
        S += R
        S += S.T  # symmetric to the last bit (numpy buffers the overlapping operand)
        S *= 0.5
        try:
            K, nis = kalman_gain(P, C, S, nu, HP)
        except np.linalg.LinAlgError:
            return belief, UpdateInfo.skip(z, "innovation covariance S is not positive definite")
        mean = belief.mean + K.dot(nu)
        cov = joseph_update(P, K, C, R)
        return belief.evolve(mean, cov), UpdateInfo(z, z_hat, nu, S, K, nis)

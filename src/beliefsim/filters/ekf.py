"""The extended Kalman filter (SPEC, scenarios q2a and q2b).

predict: mu- = f(mu, u, 0), P- = F_x P F_x^T + F_w Sigma_w F_w^T (Jacobians at mu, w = 0)
update:  nu = z (-) h(mu-) (bearing wrapped), H = dh/dx at mu-, S = H P- H^T + R,
         K from a Cholesky solve, mu+ = mu- + K nu (heading wrapped), Joseph-form P+.

An update is skipped, with the reason in its info, when the sensor cannot be
linearised at the estimate (the robot on the landmark) or S is not positive definite.
"""

from __future__ import annotations

import numpy as np

from beliefsim.filters.base import Array, Belief, PredictInfo, UpdateInfo
from beliefsim.gaussian import joseph_update, kalman_gain
from beliefsim.models.base import MeasurementModel, MotionModel


class EKF:
    """Extended Kalman filter over any MotionModel and MeasurementModel."""

    name = "ekf"

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        # (f(mu, u, 0), F_x P F_x^T + F_w Sigma_w F_w^T), written out by the model
        mean, cov = motion.predict_moments(belief.mean, belief.cov, u)
        return belief.evolve(mean, cov), PredictInfo(motion, belief.mean, u)

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        mu, P = belief.mean, belief.cov
        reason = sensor.singularity(mu)
        if reason is not None:
            return belief, UpdateInfo.skip(z, reason)
        z_hat = sensor.h(mu)
        H = sensor.H(mu)
        R = sensor.noise_cov
        nu = sensor.residual(z, z_hat)
        HP = H.dot(P)
        S = HP.dot(H.T)
        S += R
        S += S.T  # symmetric to the last bit (numpy buffers the overlapping operand)
        S *= 0.5
        try:
            K, nis = kalman_gain(P, H, S, nu, HP)
        except np.linalg.LinAlgError:
            return belief, UpdateInfo.skip(z, "innovation covariance S is not positive definite")
        mean = mu + K.dot(nu)
        cov = joseph_update(P, K, H, R)
        return belief.evolve(mean, cov), UpdateInfo(z, z_hat, nu, S, K, nis)

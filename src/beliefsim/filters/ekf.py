"""The extended Kalman filter (SPEC, scenarios q2a and q2b), written once, entry-wise.

predict: mu- = f(mu, u, 0), P- = F_x P F_x^T + F_w Sigma_w F_w^T (Jacobians at mu, w = 0)
update:  nu = z (-) h(mu-) (bearing wrapped), H = dh/dx at mu-, S = H P- H^T + R,
         K from a Cholesky solve, mu+ = mu- + K nu (heading wrapped), Joseph-form P+.

One implementation for one run and for a batch: ``update_entries`` takes a belief
held one entry at a time (``beliefsim.entries``): Python floats for one run (the
``EKF`` class, the Filter interface the runner calls), an array of N runs per
entry for the numpy Monte Carlo engine (``engine/batch.py``), and the compiled
lanes inline the straight-line form generated from the same ``entries.kalman_update``.
The prior is the model's own closed form (``predict_moments`` on floats,
``moments_entries`` on arrays: one formula, e.g. ``models.motion.diff_drive_prior``).

An update is skipped, with the reason in its info, when the sensor cannot be
linearised at the estimate (the robot on the landmark) or S is not positive definite.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.filters.base import Array, Belief, PredictInfo, UpdateInfo
from beliefsim.models.base import MeasurementModel, MotionModel

#: Why an update was skipped when the innovation covariance has no Cholesky factor.
NOT_PD = "innovation covariance S is not positive definite"


def update_entries(
    mean: en.Vec,
    P: en.Mat,
    z: en.Vec,
    sensor: MeasurementModel,
    angular: tuple[bool, ...],
    keep: dict[str, Any] | None = None,
) -> tuple[en.Vec, en.Mat, en.Entry, en.Mask]:
    """The EKF update of the SPEC, entry-wise: the sensor linearised at the prior mean,
    the innovation wrapped, then ``entries.kalman_update`` (the prior kept where the
    estimate is on a landmark or S is not positive definite). Returns the posterior,
    the NIS and the mask of runs where the update was applied; ``keep``, when given,
    receives z_hat, nu, S and K."""
    sing = sensor.singular_entries(mean)
    z_hat = sensor.h_entries(mean)
    H = sensor.H_entries(mean)
    nu = [en.sub(zi, hi) for zi, hi in zip(z, z_hat, strict=True)]
    nu = [wrap(v) if a else v for v, a in zip(nu, sensor.angular, strict=True)]
    if keep is not None:
        keep["z_hat"], keep["nu"] = z_hat, nu
    usable = not sing if isinstance(sing, bool | np.bool_) else np.logical_not(sing)
    R = en.const_mat(sensor.noise_cov)
    return en.kalman_update(mean, P, nu, H, R, usable, angular, wrap, keep)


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
        reason = sensor.singularity(belief.mean)
        if reason is not None:
            return belief, UpdateInfo.skip(z, reason)
        keep: dict[str, Any] = {}
        angular = belief.angular or (False,) * len(belief.mean)
        z = np.asarray(z, dtype=np.float64)
        mean, P, nis, ok = update_entries(
            belief.mean.tolist(), belief.cov.tolist(), z.tolist(), sensor, angular, keep
        )
        if not ok:
            return belief, UpdateInfo.skip(z, NOT_PD)
        info = UpdateInfo(
            z,
            np.array(keep["z_hat"], dtype=np.float64),
            np.array(keep["nu"], dtype=np.float64),
            np.array(keep["S"], dtype=np.float64),
            np.array(keep["K"], dtype=np.float64),
            float(nis),
        )
        return belief.evolve(np.array(mean, dtype=np.float64), np.array(P, dtype=np.float64)), info

"""The periodic steady state of a linear time-invariant scenario (SPEC, q1).

With the motion x_k = A x_{k-1} + B u + T w and one linear sensor every p steps,
the prior just before an update obeys the Riccati recursion of the p-step
lifted system: Phi = A^p, Q_p = sum_{i<p} A^i Q A^iT (Q = T^2 Sigma_w),

    P- = Phi P+ Phi^T + Q_p,   P+ = P- - P- C^T (C P- C^T + R)^-1 C P-,

whose fixed point is the solution of the discrete algebraic Riccati equation
(scipy.linalg.solve_discrete_are(Phi^T, C^T, Q_p, R)).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from beliefsim.errors import ModelError
from beliefsim.models.motion import LinearMotion
from beliefsim.models.sensors import LinearSensor
from beliefsim.scenarios.values import Scenario

Array = NDArray[np.float64]


def lifted_steady_state(scenario: Scenario) -> tuple[Array, Array]:
    """(P- just before an update, P+ just after) at the periodic steady state."""
    motion = scenario.filter_motion()
    sensors = scenario.filter_sensors()
    if not isinstance(motion, LinearMotion) or len(sensors) != 1:
        raise ModelError("steady state: expected a linear motion model and one sensor")
    sensor = sensors[0]
    if not isinstance(sensor, LinearSensor):
        raise ModelError("steady state: expected a linear sensor")
    p = scenario.sensors[0].every
    A = np.asarray(motion.A)
    Q = np.asarray(motion.Q_step)
    Phi = np.linalg.matrix_power(A, p)
    Qp = np.zeros_like(Q)
    Ai = np.eye(A.shape[0])
    for _ in range(p):
        Qp += Ai @ Q @ Ai.T
        Ai = A @ Ai
    C, R = np.asarray(sensor.C), np.asarray(sensor.noise_cov)
    prior = np.asarray(scipy.linalg.solve_discrete_are(Phi.T, C.T, Qp, R), dtype=np.float64)
    S = C @ prior @ C.T + R
    post = prior - prior @ C.T @ np.linalg.solve(S, C @ prior)
    return 0.5 * (prior + prior.T), 0.5 * (post + post.T)

"""A motion model driven by SE(2) increments: each interval's input is the motion
(dx, dy, dtheta) from the pose at its start, in that pose's frame, as a pose graph's
odometry edges give it (gtsam's ``ODOMETRY`` lines, Victoria Park):

    [x_k, y_k] = [x, y] + R(theta) ([dx, dy] + [w_x, w_y])
    theta_k    = theta + dtheta + w_theta

with w ~ N(0, noise_cov) the increment's own covariance (3x3, in the robot's frame),
so that the process covariance is Q = F_w noise_cov F_w^T, F_w = diag(R(theta), 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.models.base import freeze_noise
from beliefsim.models.odometry import PoseMotion

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Increments(PoseMotion):
    """State [x, y, theta]; input [dx, dy, dtheta]; noise on the increment (above)."""

    dt: float
    noise_cov: Array = field(default_factory=lambda: np.eye(3))
    state_names: tuple[str, ...] = ("x", "y", "theta")
    angular: tuple[bool, ...] = (False, False, True)

    def __post_init__(self) -> None:
        freeze_noise(self, (3, 3))

    @property
    def nw(self) -> int:
        return 3

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        dx, dy, dth = u[..., 0], u[..., 1], u[..., 2]
        if w is not None:
            dx, dy, dth = dx + w[..., 0], dy + w[..., 1], dth + w[..., 2]
        c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
        return np.stack(
            [
                x[..., 0] + c * dx - s * dy,
                x[..., 1] + s * dx + c * dy,
                wrap(np.asarray(x[..., 2] + dth)),
            ],
            axis=-1,
        )

    def F_x(self, x: Array, u: Array) -> Array:
        dx, dy = u[..., 0], u[..., 1]
        c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
        F = np.zeros((*np.broadcast_shapes(x.shape[:-1], u.shape[:-1]), 3, 3))
        F[..., 0, 0] = F[..., 1, 1] = F[..., 2, 2] = 1.0
        F[..., 0, 2] = -s * dx - c * dy
        F[..., 1, 2] = c * dx - s * dy
        return F

    def F_w(self, x: Array, u: Array) -> Array:
        c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
        W = np.zeros((*np.broadcast_shapes(x.shape[:-1], u.shape[:-1]), 3, 3))
        W[..., 0, 0] = W[..., 1, 1] = c
        W[..., 0, 1] = -s
        W[..., 1, 0] = s
        W[..., 2, 2] = 1.0
        return W

    # -- batch forms (one array per entry, beliefsim.entries): the numpy engine
    def f_entries(self, x: en.Vec, u: tuple[float, ...], w: en.Vec | None) -> en.Vec:
        """f for a batch: x (3 entries), u the same in every run, w (3 entries) or None."""
        dx: Any = float(u[0])
        dy: Any = float(u[1])
        dth: Any = float(u[2])
        if w is not None:
            dx, dy, dth = dx + w[0], dy + w[1], dth + w[2]
        c, s = np.cos(x[2]), np.sin(x[2])
        return [x[0] + c * dx - s * dy, x[1] + s * dx + c * dy, wrap(np.asarray(x[2] + dth))]

    def moments_entries(
        self, mean: en.Vec, P: en.Mat, u: tuple[float, ...]
    ) -> tuple[en.Vec, en.Mat]:
        """The EKF prior for a batch: (f(mu, u), F_x P F_x^T + F_w noise_cov F_w^T)."""
        dx, dy = float(u[0]), float(u[1])
        th = np.asarray(mean[2])
        c, s = np.cos(th), np.sin(th)
        F: en.Mat = [[1.0, 0.0, -s * dx - c * dy], [0.0, 1.0, c * dx - s * dy], [0.0, 0.0, 1.0]]
        W: en.Mat = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        Q = en.congruence(W, en.const_mat(self.noise_cov))
        return self.f_entries(mean, u, None), en.madd(en.congruence(F, P), Q)

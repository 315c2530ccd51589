"""A motion model driven by SE(2) increments: each interval's input is the motion
(dx, dy, dtheta) from the pose at its start, in that pose's frame, as a pose graph's
odometry edges give it (gtsam's ``ODOMETRY`` lines, Victoria Park):

    [x_k, y_k] = [x, y] + R(theta) ([dx, dy] + [w_x, w_y])
    theta_k    = theta + dtheta + w_theta

with w ~ N(0, noise_cov) the increment's own covariance (3x3, in the robot's frame),
so that the process covariance is Q = F_w noise_cov F_w^T, F_w = diag(R(theta), 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.models.base import freeze_noise
from beliefsim.models.shapes import MotionFromEntries

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Increments(MotionFromEntries):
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

    @property
    def n(self) -> int:
        return 3

    # -- written once, on entries (models.shapes.MotionFromEntries derives the rest)
    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        """x (3 entries), u (3: the increment dx, dy, dtheta), w (3) or None."""
        dx: Any = u[0]
        dy: Any = u[1]
        dth: Any = u[2]
        if w is not None:
            dx, dy, dth = dx + w[0], dy + w[1], dth + w[2]
        c, s = en.cos(x[2]), en.sin(x[2])
        return [x[0] + c * dx - s * dy, x[1] + s * dx + c * dy, wrap(x[2] + dth)]

    def F_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        dx, dy = u[0], u[1]
        th = x[2]
        c, s = en.cos(th), en.sin(th)
        return [[1.0, 0.0, -s * dx - c * dy], [0.0, 1.0, c * dx - s * dy], [0.0, 0.0, 1.0]]

    def W_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        th = x[2]
        c, s = en.cos(th), en.sin(th)
        return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]

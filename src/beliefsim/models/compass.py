"""A compass: the heading x[2] itself, z = wrap(theta + n), n ~ N(0, R) (R 1 x 1, rad²).

    h(x) = theta,   H = [0, 0, 1, 0, ...]   (a row as long as the state)

Linear in the state, but its innovation is an angle: z - h(x) is wrapped to [-pi, pi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Compass:
    """The heading (rad) of a pose state [x, y, theta, ...]."""

    noise_cov: Array
    names: tuple[str, ...] = ("heading",)
    angular: tuple[bool, ...] = (True,)
    m: int = 1

    def __post_init__(self) -> None:
        R = np.array(self.noise_cov, dtype=np.float64)
        if R.shape != (1, 1):
            raise ModelError(f"Compass.noise_cov: expected shape (1, 1), got {R.shape}")
        R.setflags(write=False)
        object.__setattr__(self, "noise_cov", R)

    def h(self, x: Array) -> Array:
        out: Array = wrap(np.asarray(x[..., 2]))[..., None]
        return out

    def H(self, x: Array) -> Array:
        J = np.zeros((*np.shape(x)[:-1], 1, np.shape(x)[-1]))
        J[..., 0, 2] = 1.0
        return J

    def measure(self, x: Array, noise: Array) -> Array:
        out: Array = wrap(self.h(x) + noise)
        return out

    def residual(self, z: Array, z_hat: Array) -> Array:
        out: Array = wrap(z - z_hat)
        return out

    def singularity(self, x: Array) -> str | None:
        return None

    # -- batch forms (one array per entry): the numpy engine
    def h_entries(self, x: en.Vec) -> en.Vec:
        return [wrap(np.asarray(x[2]))]

    def H_entries(self, x: en.Vec) -> en.Mat:
        return [[0.0, 0.0, 1.0, *([0.0] * (len(x) - 3))]]

    def singular_entries(self, x: en.Vec) -> en.Mask:
        return False

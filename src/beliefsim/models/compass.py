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
from beliefsim.models.shapes import FromEntries

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Compass(FromEntries):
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

    # -- its entry forms (one float or array per entry): every other shape comes from
    # them (models.shapes.FromEntries)
    def h_entries(self, x: en.Vec) -> en.Vec:
        return [wrap(x[2])]

    def H_entries(self, x: en.Vec) -> en.Mat:
        return [[0.0, 0.0, 1.0, *([0.0] * (len(x) - 3))]]

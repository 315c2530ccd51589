"""Measurement models (SPEC, scenarios q1/q2a and q2b), each written once as its entry
forms (``h_entries``, ``H_entries``, ``singular_entries``; a landmark sensor's with the
landmark as an argument, ``h_of``/``H_of``, which SLAM calls with its estimate); the
shapes on states and stacks come from ``models.shapes.FromEntries``.

LinearSensor: z = C x + n, n ~ N(0, R).
RangeBearing: with d = M - p (p the robot position, M the landmark),
    range   rho  = sqrt(dx^2 + dy^2)          + n_rho
    bearing beta = atan2(dy, dx) - theta       + n_beta    (wrapped to [-pi, pi))
    H = [[-dx/sqrt(q), -dy/sqrt(q),  0],
         [ dy/q,       -dx/q,       -1]],      q = dx^2 + dy^2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError
from beliefsim.models.shapes import (
    FromEntries,
    floats,
    lead_of,
    matrix,
    one_state,
    scalars,
    split,
    vector,
)

Array = NDArray[np.float64]

#: Below this range (m) the range/bearing Jacobian is not defined: the update is skipped.
LANDMARK_EPSILON = 1e-6


def _frozen(a: Array) -> Array:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class LinearSensor(FromEntries):
    """z = C x + n; C (m, n), noise_cov R (m, m)."""

    C: Array
    noise_cov: Array
    names: tuple[str, ...] = ("x", "y")

    def __post_init__(self) -> None:
        C = _frozen(self.C)
        if C.ndim != 2:
            raise ModelError(f"LinearSensor.C: expected a matrix, got shape {C.shape}")
        R = _frozen(self.noise_cov)
        m = C.shape[0]
        if R.shape != (m, m):
            raise ModelError(f"LinearSensor.noise_cov: expected shape ({m}, {m}), got {R.shape}")
        if len(self.names) != m:
            raise ModelError(f"LinearSensor.names: expected {m} names, got {len(self.names)}")
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "noise_cov", R)

    @property
    def m(self) -> int:
        return int(self.C.shape[0])

    @property
    def angular(self) -> tuple[bool, ...]:  # type: ignore[override]
        return (False,) * self.m

    def h_entries(self, x: en.Vec) -> en.Vec:
        return en.matvec(en.const_mat(self.C), x)

    def H_entries(self, x: en.Vec) -> en.Mat:
        return en.const_mat(self.C)


def singular_of(x: en.Vec, mx: Any, my: Any) -> en.Mask:
    """Where the estimate is within LANDMARK_EPSILON of the landmark (mx, my)."""
    return np.asarray(np.hypot(mx - x[0], my - x[1]) < LANDMARK_EPSILON)


class _LandmarkSensor(FromEntries):
    """A sensor of one landmark M, written once as ``h_of(x, mx, my)`` and ``H_of`` on
    entries: with the sensor's own landmark (the entry forms, ``h``, ``H``) or with any
    (``h_at``/``H_at``: SLAM's estimate, a stack of them)."""

    landmark: Array
    #: what is undefined on the landmark (the singularity's words)
    UNDEFINED = "bearing undefined"

    def h_of(self, x: en.Vec, mx: Any, my: Any) -> en.Vec:
        raise NotImplementedError

    def H_of(self, x: en.Vec, mx: Any, my: Any) -> en.Mat:
        raise NotImplementedError

    def h_entries(self, x: en.Vec) -> en.Vec:
        mx, my = self.landmark.tolist()
        return self.h_of(x, mx, my)

    def H_entries(self, x: en.Vec) -> en.Mat:
        mx, my = self.landmark.tolist()
        return self.H_of(x, mx, my)

    def singular_entries(self, x: en.Vec) -> en.Mask:
        mx, my = self.landmark.tolist()
        return singular_of(x, mx, my)

    def singular_reason(self, x: Array) -> str:
        rho = float(np.hypot(self.landmark[0] - x[0], self.landmark[1] - x[1]))
        return (
            f"estimate within {LANDMARK_EPSILON:g} m of the landmark (range {rho:.3g} m): "
            f"{self.UNDEFINED}"
        )

    def h_at(self, x: Array, M: Array) -> Array:
        """h for robot states x (..., n) and landmark positions M (..., 2)."""
        one = one_state(x, M)
        if one is not None:  # one state and landmark (a SLAM run's): floats
            mx, my = floats(M)
            return vector(self.h_of(floats(x), mx, my), ()).reshape(*one, -1)
        return vector(self.h_of(split(x), M[..., 0], M[..., 1]), lead_of(x, M))

    def H_at(self, x: Array, M: Array) -> Array:
        """dh/dx (..., m, n) at robot states x (..., n) and landmarks M (..., 2); the
        measurement depends on M - p only, so dh/dM = -dh/dx[..., :2]."""
        n = np.shape(x)[-1]
        one = one_state(x, M)  # (H_of silences its own division's warnings)
        if one is not None:
            mx, my = scalars(M)
            return matrix(self.H_of(scalars(x), mx, my), (), n).reshape(*one, -1, n)
        return matrix(self.H_of(split(x), M[..., 0], M[..., 1]), lead_of(x, M), n)


@dataclass(frozen=True, eq=False)
class RangeBearing(_LandmarkSensor):
    """Range (m) and bearing (rad, relative to the heading) to a landmark M = (mx, my)."""

    landmark: Array
    noise_cov: Array
    names: tuple[str, ...] = ("range", "bearing")
    angular: tuple[bool, ...] = (False, True)

    def __post_init__(self) -> None:
        M = _frozen(self.landmark)
        if M.shape != (2,):
            raise ModelError(f"RangeBearing.landmark: expected 2 numbers, got shape {M.shape}")
        R = _frozen(self.noise_cov)
        if R.shape != (2, 2):
            raise ModelError(f"RangeBearing.noise_cov: expected shape (2, 2), got {R.shape}")
        object.__setattr__(self, "landmark", M)
        object.__setattr__(self, "noise_cov", R)

    @property
    def m(self) -> int:
        return 2

    def h_of(self, x: en.Vec, mx: Any, my: Any) -> en.Vec:
        dx = mx - x[0]
        dy = my - x[1]
        return [np.hypot(dx, dy), wrap(np.arctan2(dy, dx) - x[2])]

    def H_of(self, x: en.Vec, mx: Any, my: Any) -> en.Mat:
        dx = mx - x[0]
        dy = my - x[1]
        q = dx * dx + dy * dy
        pad = [0.0] * (len(x) - 3)  # states after the pose (a bias) do not enter h
        with np.errstate(invalid="ignore"):  # 0/0 on the landmark, masked by singular_entries
            r = np.sqrt(q)
            return [[-dx / r, -dy / r, 0.0, *pad], [dy / q, -dx / q, -1.0, *pad]]

    def place(self, x: Array, z: Array) -> tuple[Array, Array, Array]:
        """The inverse observation: the landmark M = p + r (cos a, sin a), a = theta + b,
        that robot states x (..., n) would see as z = (r, b) (..., 2), with its Jacobians
        G_x = dM/dx (..., 2, n) and G_z = dM/dz (..., 2, 2)."""
        r = z[..., 0]
        a = x[..., 2] + z[..., 1]
        c, s = np.cos(a), np.sin(a)
        M = np.stack([x[..., 0] + r * c, x[..., 1] + r * s], axis=-1)
        Gx = np.zeros((*M.shape[:-1], 2, x.shape[-1]))
        Gx[..., 0, 0] = Gx[..., 1, 1] = 1.0
        Gx[..., 0, 2] = -r * s
        Gx[..., 1, 2] = r * c
        Gz = np.stack([np.stack([c, -r * s], axis=-1), np.stack([s, r * c], axis=-1)], axis=-2)
        return M, Gx, Gz


def _one_component(obj: object, landmark: Array, noise_cov: Array) -> None:
    """Validate and freeze a one-component landmark sensor's map point and R (1, 1)."""
    name = type(obj).__name__
    M = _frozen(landmark)
    if M.shape != (2,):
        raise ModelError(f"{name}.landmark: expected 2 numbers, got shape {M.shape}")
    R = _frozen(noise_cov)
    if R.shape != (1, 1):
        raise ModelError(f"{name}.noise_cov: expected shape (1, 1), got {R.shape}")
    object.__setattr__(obj, "landmark", M)
    object.__setattr__(obj, "noise_cov", R)


@dataclass(frozen=True, eq=False)
class RangeOnly(_LandmarkSensor):
    """Range (m) to a landmark M: z = sqrt(dx^2 + dy^2) + bias + n, H = [-dx/r, -dy/r, 0...].

    ``bias`` is a known offset of every reading (a radio's range that reads long);
    ``bias_state`` the index of a state component estimated online that adds to it. The
    state may have any number of components after x, y.
    """

    landmark: Array
    noise_cov: Array
    bias: float = 0.0
    bias_state: int | None = None
    #: the index of a state s estimated online that scales the range: (1 + s) r + bias
    scale_state: int | None = None
    names: tuple[str, ...] = ("range",)
    angular: tuple[bool, ...] = (False,)
    m: int = 1
    UNDEFINED = "range gradient undefined"

    def __post_init__(self) -> None:
        _one_component(self, self.landmark, self.noise_cov)

    def h_of(self, x: en.Vec, mx: Any, my: Any) -> en.Vec:
        b: en.Entry = self.bias if self.bias_state is None else self.bias + x[self.bias_state]
        r = np.hypot(mx - x[0], my - x[1])
        if self.scale_state is not None:
            r = r * (1.0 + x[self.scale_state])
        return [en.add(r, b)]

    def H_of(self, x: en.Vec, mx: Any, my: Any) -> en.Mat:
        dx = mx - x[0]
        dy = my - x[1]
        k: en.Entry = 1.0 if self.scale_state is None else 1.0 + x[self.scale_state]
        with np.errstate(invalid="ignore"):  # 0/0 on the landmark, masked by singular_entries
            r = np.hypot(dx, dy)
            row: en.Vec = [-k * dx / r, -k * dy / r, *([0.0] * (len(x) - 2))]
        if self.bias_state is not None:
            row[self.bias_state] = 1.0
        if self.scale_state is not None:
            row[self.scale_state] = r
        return [row]


@dataclass(frozen=True, eq=False)
class BearingOnly(_LandmarkSensor):
    """Bearing (rad, relative to the heading x[2]) to a landmark M: z = wrap(atan2(dy, dx)
    - theta) + n, H = [dy/q, -dx/q, -1, 0...]."""

    landmark: Array
    noise_cov: Array
    names: tuple[str, ...] = ("bearing",)
    angular: tuple[bool, ...] = (True,)
    m: int = 1

    def __post_init__(self) -> None:
        _one_component(self, self.landmark, self.noise_cov)

    def h_of(self, x: en.Vec, mx: Any, my: Any) -> en.Vec:
        return [wrap(np.arctan2(my - x[1], mx - x[0]) - x[2])]

    def H_of(self, x: en.Vec, mx: Any, my: Any) -> en.Mat:
        dx = mx - x[0]
        dy = my - x[1]
        q = dx * dx + dy * dy
        with np.errstate(invalid="ignore"):  # 0/0 on the landmark, masked by singular_entries
            return [[dy / q, -dx / q, -1.0, *([0.0] * (len(x) - 3))]]

"""Angles: wrapping to [-pi, pi) and differences. Radians throughout."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import overload

import numpy as np
from numpy.typing import NDArray

_TWO_PI = 2.0 * math.pi


@overload
def wrap(angle: float) -> float: ...
@overload
def wrap(angle: NDArray[np.float64]) -> NDArray[np.float64]: ...
def wrap(angle: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """Wrap ``angle`` (rad, scalar or array) to the half-open interval [-pi, pi).

    wrap(a) = a - 2 pi floor((a + pi) / 2 pi). The result is exactly -pi for
    a = pi (the interval is closed at -pi) and never NaN for finite input. Angles
    already in [-pi, pi) come back unchanged, bit for bit (an array with nothing
    to wrap is returned as it is, not copied). NaN stays NaN.
    """
    if isinstance(angle, np.ndarray):
        if angle.ndim == 0:
            return np.asarray(wrap(float(angle)))
        if angle.size and angle.min() >= -math.pi and angle.max() < math.pi:
            return angle  # the common case in a batch: nothing to wrap, no copy made
        bad = (angle < -math.pi) | (angle >= math.pi)
        fixed = angle.copy()
        fixed[bad] = _wrap_array(angle[bad])
        return fixed
    angle = float(angle)
    if -math.pi <= angle < math.pi:
        return angle
    out_f = math.fmod(angle + math.pi, _TWO_PI)
    if out_f < 0.0:
        out_f += _TWO_PI
    out_f -= math.pi
    return out_f - _TWO_PI if out_f >= math.pi else out_f


def _wrap_array(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.mod(angle + math.pi, _TWO_PI) - math.pi
    # np.mod can round up to exactly 2 pi for tiny negative inputs.
    out = np.where(out >= math.pi, out - _TWO_PI, out)
    inside = (angle >= -math.pi) & (angle < math.pi)
    result: NDArray[np.float64] = np.where(inside, angle, out)
    return result


@overload
def diff(a: float, b: float) -> float: ...
@overload
def diff(a: NDArray[np.float64], b: NDArray[np.float64] | float) -> NDArray[np.float64]: ...
def diff(
    a: float | NDArray[np.float64], b: float | NDArray[np.float64]
) -> float | NDArray[np.float64]:
    """The signed smallest angle from b to a, wrap(a - b), in [-pi, pi)."""
    return wrap(a - b)


def wrap_components(x: NDArray[np.float64], angular: Sequence[bool]) -> NDArray[np.float64]:
    """Wrap, in place, the components of x (..., n) flagged in ``angular`` (``wrap``
    on each of them: values already in [-pi, pi) keep their bits); returns x."""
    for i, a in enumerate(angular):
        if a:
            x[..., i] = wrap(x[..., i])
    return x

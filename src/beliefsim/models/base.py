"""The two model roles, as protocols: a motion model and a measurement model.

``OwnMotionModel`` and ``OwnMeasurementModel`` are what a model written in Python
provides (``models/python.py``: a class named in a scenario file or passed to
``beliefsim.build_scenario``); every built-in model satisfies them too. ``MotionModel``
and ``MeasurementModel`` extend them with what the library's filters and engines call
(the entry forms of the numpy batch, the wrapped measurement, the EKF prior): the
adapters of ``models/python.py`` give a user's model those, the built-in models derive
them from their entry forms (``models/shapes.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from beliefsim import entries as en

Array = NDArray[np.float64]


def freeze_noise(model: object, shape: tuple[int, int]) -> None:
    """Replace a frozen dataclass model's ``noise_cov`` by a read-only float64 copy of
    ``shape`` (a one-line ModelError naming the class otherwise)."""
    from beliefsim.errors import ModelError

    S = np.array(model.noise_cov, dtype=np.float64)  # type: ignore[attr-defined]
    if S.shape != shape:
        raise ModelError(f"{type(model).__name__}.noise_cov: expected shape {shape}, got {S.shape}")
    S.setflags(write=False)
    object.__setattr__(model, "noise_cov", S)


@runtime_checkable
class OwnMotionModel(Protocol):
    """A motion model as a user writes it: x_k = f(x_{k-1}, u_k, w_k), w ~ N(0,
    noise_cov). ``f`` takes a stack of states (..., n) and w (..., nw) or None; ``F_x``
    and ``F_w`` are df/dx (n, n) and df/dw (n, nw) at w = 0 (each may also take a
    keyword ``dt``). Optional: ``angular`` (one flag per state), ``input_names``."""

    @property
    def state_names(self) -> tuple[str, ...]: ...
    @property
    def noise_cov(self) -> Array: ...
    def f(self, x: Array, u: Array, w: Array | None = None) -> Array: ...
    def F_x(self, x: Array, u: Array) -> Array: ...
    def F_w(self, x: Array, u: Array) -> Array: ...


@runtime_checkable
class OwnMeasurementModel(Protocol):
    """A measurement model as a user writes it: z = h(x) + n, n ~ N(0, noise_cov). ``h``
    takes a stack of states (..., n); ``H`` is dh/dx (m, n). Optional: ``angular``, and
    ``singularity(x)`` (a reason to skip an update, or None)."""

    @property
    def names(self) -> tuple[str, ...]: ...
    @property
    def noise_cov(self) -> Array: ...
    def h(self, x: Array) -> Array: ...
    def H(self, x: Array) -> Array: ...


class MotionModel(OwnMotionModel, Protocol):
    """x_k = f(x_{k-1}, u_k, w_k), w_k ~ N(0, noise_cov), one step of ``dt`` seconds."""

    @property
    def state_names(self) -> tuple[str, ...]: ...
    @property
    def angular(self) -> tuple[bool, ...]:
        """True for each state component that is an angle (wrapped to [-pi, pi))."""
        ...

    @property
    def dt(self) -> float: ...
    @property
    def noise_cov(self) -> Array:
        """Covariance of the noise input w, shape (nw, nw), in the units of w."""
        ...

    @property
    def n(self) -> int: ...
    @property
    def nw(self) -> int: ...
    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        """The next state, (..., n), from x (..., n), u (..., 2), w (..., nw) or None (w = 0)."""
        ...

    def F_x(self, x: Array, u: Array) -> Array:
        """df/dx at (x, u, w = 0), shape (..., n, n)."""
        ...

    def F_w(self, x: Array, u: Array) -> Array:
        """df/dw at (x, u, w = 0), shape (..., n, nw)."""
        ...

    def Q(self, x: Array, u: Array) -> Array:
        """The per-step process covariance F_w noise_cov F_w^T, shape (..., n, n)."""
        ...

    def residual(self, a: Array, b: Array) -> Array:
        """a - b with angular components wrapped."""
        ...

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        """The linearised prior of one belief: (f(mu, u, 0), F_x P F_x^T + Q(mu, u)).

        mean (n,), cov (n, n) symmetric; returns fresh, writable arrays, the
        covariance exactly symmetric. Models write it out for their structure (the
        EKF's hot path); tests hold it to the generic formula.
        """
        ...

    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        """f for a batch of runs, one array (or float) per component (beliefsim.entries)."""
        ...

    def moments_entries(self, mean: en.Vec, P: en.Mat, u: Sequence[Any]) -> tuple[en.Vec, en.Mat]:
        """predict_moments for a batch of runs, one array (or float) per entry."""
        ...


class MeasurementModel(OwnMeasurementModel, Protocol):
    """z = h(x) + n, n ~ N(0, noise_cov)."""

    @property
    def names(self) -> tuple[str, ...]: ...
    @property
    def angular(self) -> tuple[bool, ...]: ...
    @property
    def noise_cov(self) -> Array: ...
    @property
    def m(self) -> int: ...
    def h(self, x: Array) -> Array:
        """The noise-free measurement, (..., m)."""
        ...

    def H(self, x: Array) -> Array:
        """dh/dx, shape (..., m, n)."""
        ...

    def measure(self, x: Array, noise: Array) -> Array:
        """h(x) + noise with angular components wrapped: what the sensor reports."""
        ...

    def residual(self, z: Array, z_hat: Array) -> Array:
        """z - z_hat with angular components wrapped to [-pi, pi)."""
        ...

    def singularity(self, x: Array) -> str | None:
        """Why the model cannot be linearised at x (a state (n,)), or None when it can."""
        ...

    def h_entries(self, x: en.Vec) -> en.Vec:
        """h for a batch of runs, one array (or float) per component (beliefsim.entries)."""
        ...

    def H_entries(self, x: en.Vec) -> en.Mat:
        """dh/dx for a batch of runs, one array (or float) per entry."""
        ...

    def singular_entries(self, x: en.Vec) -> en.Mask:
        """Where in the batch the model cannot be linearised (the update is skipped)."""
        ...

"""A measurement model written once, as its entry forms; the other shapes derived.

A built-in sensor writes ``h_entries``, ``H_entries`` and ``singular_entries`` on
entries (``beliefsim.entries``: one float per component for one state, one array per
component for a stack of states or a batch of runs). ``FromEntries`` derives from them
what the filters call on states (n,) and stacks (..., n): ``h`` (..., m), ``H``
(..., m, n), ``measure`` and ``residual`` (angles wrapped by the model's ``angular``) and
``singularity`` (the reason an update is skipped). The numpy batch, the one-run EKF's
update, the UKF's and PF's stacks and the compiled lanes (traced from the same entry
forms, engine/_trace.py) therefore run one formula.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap_components

Array = NDArray[np.float64]


def split(x: Any) -> list[Any]:
    """A state (n,) or a stack (..., n) as its entries: x[..., i] for each component
    (numpy scalars for one state: a division by zero gives inf, as on a stack)."""
    a = np.asarray(x, dtype=np.float64)
    return [a[..., i] for i in range(a.shape[-1])]


def vector(entries: Sequence[Any], lead: tuple[int, ...]) -> Array:
    """Entries (floats or arrays broadcasting to ``lead``) as one array (*lead, m)."""
    return np.stack(
        [np.broadcast_to(np.asarray(v, dtype=np.float64), lead) for v in entries], axis=-1
    )


def matrix(rows: en.Mat, lead: tuple[int, ...], n: int) -> Array:
    """Entry rows (floats or arrays) as one array (*lead, m, n); a structural 0.0 stays 0."""
    J = np.zeros((*lead, len(rows), n))
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            if not (isinstance(v, float) and v == 0.0):
                J[..., i, j] = v
    return J


class FromEntries:
    """The stack shapes of a measurement model from its entry forms (module docstring).
    A model gives ``angular``, ``h_entries``, ``H_entries``, ``singular_entries`` and,
    when it can be singular, ``singular_reason(x)``."""

    angular: tuple[bool, ...]

    def h_entries(self, x: en.Vec) -> en.Vec:
        raise NotImplementedError

    def H_entries(self, x: en.Vec) -> en.Mat:
        raise NotImplementedError

    def singular_entries(self, x: en.Vec) -> en.Mask:
        return False

    def singular_reason(self, x: Array) -> str:
        return "the model cannot be linearised at this state"

    def h(self, x: Array) -> Array:
        """The noise-free measurement, (..., m), of a state (n,) or a stack (..., n)."""
        return vector(self.h_entries(split(x)), np.shape(x)[:-1])

    def H(self, x: Array) -> Array:
        """dh/dx, (..., m, n)."""
        return matrix(self.H_entries(split(x)), np.shape(x)[:-1], np.shape(x)[-1])

    def measure(self, x: Array, noise: Array) -> Array:
        """h(x) + noise, angles wrapped: what the sensor reports."""
        return wrap_components(self.h(x) + noise, self.angular)

    def residual(self, z: Array, z_hat: Array) -> Array:
        """z - z_hat, angles wrapped."""
        return wrap_components(np.array(z - z_hat, dtype=np.float64), self.angular)

    def singularity(self, x: Array) -> str | None:
        """Why the model cannot be linearised at the state x (n,), or None."""
        return self.singular_reason(x) if bool(self.singular_entries(split(x))) else None

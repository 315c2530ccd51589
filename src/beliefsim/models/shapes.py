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

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap_components

Array = NDArray[np.float64]


def split(x: Any) -> list[Any]:
    """A state (n,) or a stack (..., n) as its entries: Python floats for one state (the
    one-run path's scalar arithmetic), x[..., i] for each component of a stack."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 1:
        out: list[Any] = a.tolist()
        return out
    return [a[..., i] for i in range(a.shape[-1])]


def vector(entries: Sequence[Any], lead: tuple[int, ...]) -> Array:
    """Entries (floats or arrays broadcasting to ``lead``) as one array (*lead, m)."""
    if not lead:
        return np.array([float(v) for v in entries], dtype=np.float64)
    out = np.empty((*lead, len(entries)))
    for i, v in enumerate(entries):
        out[..., i] = v
    return out


def matrix(rows: en.Mat, lead: tuple[int, ...], n: int) -> Array:
    """Entry rows (floats or arrays) as one array (*lead, m, n); a structural 0.0 stays 0."""
    if not lead:
        return np.array([[float(v) for v in row] for row in rows], dtype=np.float64)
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
        if np.ndim(x) == 1:  # one state (the truth's measurement): floats
            return np.array(
                self.h_entries(np.asarray(x, dtype=np.float64).tolist()), dtype=np.float64
            )
        lead = one_state(x)
        if lead is not None:
            return vector(self.h_entries(floats(x)), ()).reshape(*lead, -1)
        return vector(self.h_entries(split(x)), np.shape(x)[:-1])

    def H(self, x: Array) -> Array:
        """dh/dx, (..., m, n)."""
        n = np.shape(x)[-1]
        lead = one_state(x)
        if lead is not None:  # (a division in H_entries silences its own warnings)
            return matrix(self.H_entries(scalars(x)), (), n).reshape(*lead, -1, n)
        return matrix(self.H_entries(split(x)), np.shape(x)[:-1], n)

    def measure(self, x: Array, noise: Array) -> Array:
        """h(x) + noise, angles wrapped: what the sensor reports."""
        return wrap_components(self.h(x) + noise, self.angular)

    def residual(self, z: Array, z_hat: Array) -> Array:
        """z - z_hat, angles wrapped."""
        return wrap_components(np.array(z - z_hat, dtype=np.float64), self.angular)

    def singularity(self, x: Array) -> str | None:
        """Why the model cannot be linearised at the state x (n,), or None."""
        return self.singular_reason(x) if bool(self.singular_entries(split(x))) else None


def lead_of(*arrays: Any) -> tuple[int, ...]:
    """The stack shape the states, inputs and noises broadcast to (their axes but the last)."""
    shapes: list[tuple[int, ...]] = [tuple(np.shape(a)[:-1]) for a in arrays if a is not None]
    if all(sh == shapes[0] for sh in shapes):
        return shapes[0]
    return tuple(int(d) for d in np.broadcast_shapes(*shapes))


def one_state(*arrays: Any) -> tuple[int, ...] | None:
    """The stack shape when the arrays hold one state each (their leading axes of size 1:
    a state (n,), a stack of one (1, n)), else None. One state takes the entry forms on
    floats: scalar arithmetic, the one-run path's."""
    lead: tuple[int, ...] = ()
    for a in arrays:
        if a is None:
            continue
        sh = np.shape(a)[:-1]
        if math.prod(sh) != 1:
            return None
        if len(sh) > len(lead):
            lead = sh
    return lead


def floats(a: Any) -> en.Vec:
    """One state's components as Python floats."""
    return list(np.asarray(a, dtype=np.float64).reshape(-1).tolist())


def scalars(a: Any) -> list[Any]:
    """One state's components as numpy scalars: a Jacobian's division by zero (a robot on
    its landmark) gives inf, as on a stack, where Python floats would raise."""
    return list(np.asarray(a, dtype=np.float64).reshape(-1))


class MotionFromEntries:
    """A motion model written once, as its entry forms (floats for one state, arrays for a
    stack or a batch of runs):

    - ``f_entries(x, u, w)``: the next state (w None: no noise);
    - ``F_entries(x, u)``: df/dx, n x n; ``W_entries(x, u)``: df/dw, n x nw (at w = 0).

    Derived: ``f``, ``F_x``, ``F_w`` and ``Q`` (= F_w noise_cov F_w^T) on states (n,) and
    stacks (..., n) with inputs (p,) or (..., p); ``residual`` (angles wrapped);
    ``moments_entries``, the EKF prior (f(mu, u), F P F^T + W noise_cov W^T) on entries,
    unless the model writes a closed form of it; ``predict_moments``, that prior for one
    belief (matrices; or the closed form on floats: ``closed_form_moments``). The model
    gives ``angular`` and ``noise_cov``."""

    def f_entries(self, x: en.Vec, u: Sequence[Any], w: en.Vec | None) -> en.Vec:
        raise NotImplementedError

    def F_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        raise NotImplementedError

    def W_entries(self, x: en.Vec, u: Sequence[Any]) -> en.Mat:
        raise NotImplementedError

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        """The next state, (..., n), from x (..., n), u (..., p), w (..., nw) or None."""
        if np.ndim(x) == 1 and np.ndim(u) == 1 and (w is None or np.ndim(w) == 1):
            # one state (the truth's step): the entry form on floats
            out1 = self.f_entries(
                np.asarray(x, dtype=np.float64).tolist(),
                np.asarray(u, dtype=np.float64).tolist(),
                None if w is None else np.asarray(w, dtype=np.float64).tolist(),
            )
            return np.array(out1, dtype=np.float64)
        lead = one_state(x, u, w)
        if lead is not None:  # a stack of one (SLAM's, the smoother's): floats
            ws = None if w is None else floats(w)
            out = self.f_entries(floats(x), floats(u), ws)
            return vector(out, ()).reshape(*lead, -1)
        ws = None if w is None else split(w)
        return vector(self.f_entries(split(x), split(u), ws), lead_of(x, u, w))

    def F_x(self, x: Array, u: Array) -> Array:
        """df/dx at (x, u, w = 0), (..., n, n)."""
        n = np.shape(x)[-1]
        lead = one_state(x, u)
        if lead is not None:
            return matrix(self.F_entries(floats(x), floats(u)), (), n).reshape(*lead, n, n)
        return matrix(self.F_entries(split(x), split(u)), lead_of(x, u), n)

    def F_w(self, x: Array, u: Array) -> Array:
        """df/dw at (x, u, w = 0), (..., n, nw)."""
        n, nw = np.shape(x)[-1], int(np.shape(cast(Any, self).noise_cov)[0])
        lead = one_state(x, u)
        if lead is not None:
            return matrix(self.W_entries(floats(x), floats(u)), (), nw).reshape(*lead, n, nw)
        return matrix(self.W_entries(split(x), split(u)), lead_of(x, u), nw)

    def Q(self, x: Array, u: Array) -> Array:
        """The step's process covariance F_w noise_cov F_w^T, (..., n, n)."""
        W = self.F_w(x, u)
        out: Array = W @ cast(Any, self).noise_cov @ W.swapaxes(-1, -2)
        return out

    def residual(self, a: Array, b: Array) -> Array:
        """a - b, angles wrapped."""
        return wrap_components(np.array(a - b, dtype=np.float64), cast(Any, self).angular)

    def moments_entries(self, mean: en.Vec, P: en.Mat, u: Sequence[Any]) -> tuple[en.Vec, en.Mat]:
        """The EKF prior on entries: (f(mu, u), F P F^T + W noise_cov W^T)."""
        F, W = self.F_entries(mean, u), self.W_entries(mean, u)
        Q = en.congruence(W, en.const_mat(cast(Any, self).noise_cov))
        return self.f_entries(mean, u, None), en.madd(en.congruence(F, P), Q)

    def predict_moments(self, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
        """The EKF prior of one belief, (f(mu, u), F P F^T + Q) as matrices of the derived
        F_x and Q (on one belief of a wide state, numpy's products cost less than the
        entries' Python loops); a model with a closed form says ``closed_form_moments``."""
        return generic_moments(self, mean, cov, u)


def closed_form_moments(model: Any, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
    """A model's own closed-form prior (its ``moments_entries``) on one belief's floats."""
    mu, P = model.moments_entries(mean.tolist(), cov.tolist(), np.asarray(u).tolist())
    return np.array(mu, dtype=np.float64), np.array(P, dtype=np.float64)


def generic_moments(model: Any, mean: Array, cov: Array, u: Array) -> tuple[Array, Array]:
    """The EKF prior from the model's f, F_x and Q: (f(mu, u, 0), F P F^T + Q)."""
    F = model.F_x(mean, u)
    P = F @ cov @ F.T + model.Q(mean, u)
    P = 0.5 * (P + P.T)
    return np.asarray(model.f(mean, u), dtype=np.float64), P

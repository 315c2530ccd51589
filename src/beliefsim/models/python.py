"""Your own models, written in Python: the adapters that give every filter and view a
user's class, and the check of its Jacobians.

What a class provides is the protocol ``models.base.OwnMotionModel`` or
``OwnMeasurementModel``, which the built-in models satisfy too. A motion model is any
object with

    state_names  tuple of names (the record's columns; "x", "y" first for the views)
    input_names  tuple of names of the inputs u (may be empty)
    angular      tuple of bools, True for each state that is an angle (default: none)
    noise_cov    (nw, nw) covariance of the noise input w
    f(x, u, w)   the next state, for x (..., n), u (p,), w (..., nw) or None (w = 0)
    F_x(x, u)    df/dx at w = 0, (n, n) for one state x (n,)
    F_w(x, u)    df/dw at w = 0, (n, nw)

(``f``, ``F_x`` and ``F_w`` may take a keyword ``dt``: each step's own length is passed,
as a data run's steps may differ; without it every step is the scenario's dt)

and a measurement model any object with

    names        tuple of the measurement components' names
    angular      tuple of bools, True for each component that is an angle (default: none)
    noise_cov    (m, m)
    h(x)         the noise-free measurement, (..., m) for x (..., n)
    H(x)         dh/dx, (m, n) for one state x (n,)

``f`` and ``h`` must accept a stack of states (the UKF's sigma points, the PF's
particles, the runs of a Monte Carlo batch): write them with ``x[..., i]``. Angles
are wrapped by the adapters. The numpy engine runs such models for every filter:
f and h on the stack of runs, the Jacobians state by state.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim import entries as en
from beliefsim.angles import wrap
from beliefsim.errors import ModelError
from beliefsim.models.odometry import GenericPrior, stack, stack_moments

Array = NDArray[np.float64]

#: Finite differences: central, step h (1 + |x|); a Jacobian is refused when it differs
#: by more than TOLERANCE (1 + |numerical|) in any entry.
STEP = 1e-6
TOLERANCE = 1e-4


def _wrap_flags(a: Array, flags: tuple[bool, ...]) -> Array:
    out = np.array(a, dtype=np.float64)
    for i, ang in enumerate(flags):
        if ang:
            out[..., i] = wrap(np.asarray(out[..., i]))
    return out


def _unavailable(name: str) -> ModelError:
    return ModelError(
        f"{name}: a model written in Python is not stored in a record's scenario.toml; "
        "build the scenario again with beliefsim.build_scenario to run it"
    )


@dataclass(frozen=True, eq=False)
class PyMotion(GenericPrior):
    """A user's motion model as the library's MotionModel (``user`` None: read from a
    record, which names the model but cannot run it)."""

    user: Any
    dt: float
    noise_cov: Array
    state_names: tuple[str, ...]
    angular: tuple[bool, ...]
    label: str = "python motion model"

    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def nw(self) -> int:
        return int(np.shape(self.noise_cov)[0])

    def _model(self) -> Any:
        if self.user is None:
            raise _unavailable(self.label)
        return self.user

    def _call(self, method: str, *args: Any) -> Any:
        fn = getattr(self._model(), method)
        return fn(*args, dt=self.dt) if _takes_dt(fn) else fn(*args)

    def f(self, x: Array, u: Array, w: Array | None = None) -> Array:
        out = np.asarray(self._call("f", x, u, w), dtype=np.float64)
        lead = (
            np.shape(x)[:-1]
            if w is None
            else np.broadcast_shapes(np.shape(x)[:-1], np.shape(w)[:-1])
        )
        want = (*lead, self.n)
        _shape(self.label, "f", out.shape, want, "one next state per state given")
        return _wrap_flags(out, self.angular)

    def F_x(self, x: Array, u: Array) -> Array:
        n = self.n
        return _per_state(lambda xi: self._call("F_x", xi, u), x, self.label, "F_x", (n, n))

    def F_w(self, x: Array, u: Array) -> Array:
        shape = (self.n, self.nw)
        return _per_state(lambda xi: self._call("F_w", xi, u), x, self.label, "F_w", shape)

    def Q(self, x: Array, u: Array) -> Array:
        W = self.F_w(x, u)
        Q: Array = W @ self.noise_cov @ W.swapaxes(-1, -2)
        return Q

    def residual(self, a: Array, b: Array) -> Array:
        return _wrap_flags(a - b, self.angular)

    # -- batch forms: f on the stack of runs, the Jacobians state by state
    def f_entries(self, x: en.Vec, u: Any, w: en.Vec | None) -> en.Vec:
        out = self.f(stack(x), np.asarray(u, dtype=np.float64), None if w is None else stack(w))
        return [out[..., i] for i in range(out.shape[-1])]

    def F_entries(self, x: en.Vec, u: Any) -> en.Mat:
        F = self.F_x(stack(x), np.asarray(u, dtype=np.float64))
        return [[F[..., i, j] for j in range(F.shape[-1])] for i in range(F.shape[-2])]

    def W_entries(self, x: en.Vec, u: Any) -> en.Mat:
        W = self.F_w(stack(x), np.asarray(u, dtype=np.float64))
        return [[W[..., i, j] for j in range(W.shape[-1])] for i in range(W.shape[-2])]

    def moments_entries(self, mean: en.Vec, P: en.Mat, u: Any) -> tuple[en.Vec, en.Mat]:
        return self.f_entries(mean, u, None), stack_moments(self, mean, P, u)


@dataclass(frozen=True, eq=False)
class PySensor:
    """A user's measurement model as the library's MeasurementModel."""

    user: Any
    noise_cov: Array
    names: tuple[str, ...]
    angular: tuple[bool, ...]
    label: str = "python measurement model"

    @property
    def m(self) -> int:
        return len(self.names)

    def _model(self) -> Any:
        if self.user is None:
            raise _unavailable(self.label)
        return self.user

    def h(self, x: Array) -> Array:
        out = np.asarray(self._model().h(x), dtype=np.float64)
        want = (*np.shape(x)[:-1], self.m)
        _shape(self.label, "h", out.shape, want, f"{self.m} components per state given")
        return _wrap_flags(out, self.angular)

    def H(self, x: Array) -> Array:
        n = int(np.shape(x)[-1])
        return _per_state(lambda xi: self._model().H(xi), x, self.label, "H", (self.m, n))

    def measure(self, x: Array, noise: Array) -> Array:
        return _wrap_flags(self.h(x) + noise, self.angular)

    def residual(self, z: Array, z_hat: Array) -> Array:
        return _wrap_flags(z - z_hat, self.angular)

    def singularity(self, x: Array) -> str | None:
        check = getattr(self._model(), "singularity", None)
        return None if check is None else check(x)

    # -- batch forms: h on the stack of runs, H and the singularity state by state
    def h_entries(self, x: en.Vec) -> en.Vec:
        out = self.h(stack(x))
        return [out[..., i] for i in range(out.shape[-1])]

    def H_entries(self, x: en.Vec) -> en.Mat:
        J = self.H(stack(x))
        return [[J[..., i, j] for j in range(J.shape[-1])] for i in range(J.shape[-2])]

    def singular_entries(self, x: en.Vec) -> en.Mask:
        if getattr(self._model(), "singularity", None) is None:
            return False
        X = stack(x)
        if X.ndim == 1:
            return self.singularity(X) is not None
        return np.array([self.singularity(xi) is not None for xi in X])


def _takes_dt(fn: Any) -> bool:
    """Whether the user's method takes a keyword ``dt`` (by name or ``**kwargs``)."""
    return _signature_takes_dt(getattr(fn, "__func__", fn))


@lru_cache(maxsize=256)
def _signature_takes_dt(fn: Any) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    p = params.get("dt")
    if p is not None:
        return p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    return any(q.kind == q.VAR_KEYWORD for q in params.values())


def _shape(label: str, method: str, got: tuple[int, ...], want: tuple[int, ...], what: str) -> None:
    """ModelError naming the user's model and method when it returned the wrong shape."""
    if tuple(got) != tuple(want):
        raise ModelError(
            f"{label}.{method}: expected an array of shape {tuple(want)} ({what}), "
            f"got shape {tuple(got)}"
        )


def _per_state(fn: Any, x: Array, label: str, method: str, shape: tuple[int, int]) -> Array:
    """A Jacobian the user wrote for one state, applied to one state or a stack, each
    result checked to be ``shape``."""
    x = np.asarray(x, dtype=np.float64)

    def one(xi: Array) -> Array:
        J = np.asarray(fn(xi), dtype=np.float64)
        _shape(label, method, J.shape, shape, "for one state")
        return J

    if x.ndim == 1:
        return one(x)
    flat = x.reshape(-1, x.shape[-1])
    out = np.array([one(xi) for xi in flat])
    return out.reshape(*x.shape[:-1], *out.shape[1:])


def _numerical(fn: Any, at: Array, residual: Any) -> Array:
    cols = []
    for i in range(len(at)):
        h = STEP * (1.0 + abs(float(at[i])))
        d = np.zeros(len(at))
        d[i] = h
        cols.append(residual(np.asarray(fn(at + d)), np.asarray(fn(at - d))) / (2 * h))
    return np.stack(cols, axis=-1)


def _compare(label: str, method: str, J: Any, num: Array, where: str) -> None:
    J = np.asarray(J, dtype=np.float64)
    if J.shape != num.shape:
        raise ModelError(f"{label}.{method}: expected shape {num.shape}, got {J.shape} ({where})")
    err = np.abs(J - num) / (1.0 + np.abs(num))
    if not np.all(np.isfinite(J)) or err.max() > TOLERANCE:
        i, j = np.unravel_index(
            int(np.nanargmax(np.where(np.isfinite(err), err, np.inf))), err.shape
        )
        size = float(np.abs(J - num)[i, j])
        raise ModelError(
            f"{label}.{method}: differs from finite differences by {size:.3g} "
            f"at entry [{i}, {j}] (yours {float(J[i, j]):.6g}, numerical {float(num[i, j]):.6g}; "
            f"{where})"
        )


def _require(label: str, user: Any, methods: dict[str, str]) -> None:
    for name, call in methods.items():
        if not callable(getattr(user, name, None)):
            raise ModelError(f"{label}: expected a method {call}, got none")


def check_motion(model: PyMotion, states: list[Array], u: Array) -> None:
    """ModelError naming the model, the method and the mismatch when F_x or F_w is not
    the derivative of f at these states (and input u)."""
    user = model._model()  # a model read back without its code: say so here
    _require(model.label, user, {"f": "f(x, u, w)", "F_x": "F_x(x, u)", "F_w": "F_w(x, u)"})
    nw = model.nw
    for x in states:
        where = f"x = {np.round(x, 4).tolist()}, u = {np.round(u, 4).tolist()}"

        def of_x(xx: Array) -> Array:
            return model.f(xx, u)

        def of_w(ww: Array, x: Array = x) -> Array:
            return model.f(x, u, ww)

        model.f(x, u)  # f's own shape first: a wrong f is not blamed on F_x
        _compare(model.label, "F_x", model.F_x(x, u), _numerical(of_x, x, model.residual), where)
        w0 = np.zeros(nw)
        _compare(model.label, "F_w", model.F_w(x, u), _numerical(of_w, w0, model.residual), where)


def check_sensor(model: PySensor, states: list[Array]) -> None:
    """ModelError when H is not the derivative of h at these states."""
    _require(model.label, model._model(), {"h": "h(x)", "H": "H(x)"})
    for x in states:
        if model.singularity(x) is not None:
            continue
        where = f"x = {np.round(x, 4).tolist()}"
        model.h(x)  # h's own shape first
        _compare(model.label, "H", model.H(x), _numerical(model.h, x, model.residual), where)


def python_motion(user: Any, dt: float) -> PyMotion:
    """A motion model written in Python (the protocol above) as the library's own, over
    steps of ``dt``: what the filters take (``beliefsim.filters.EKF().predict(belief, u,
    python_motion(mine, 0.1))``) on your own arrays, without a scenario."""
    names = tuple(user.state_names)
    flags = tuple(bool(a) for a in getattr(user, "angular", (False,) * len(names)))
    cov = np.array(user.noise_cov, dtype=np.float64)
    return PyMotion(user, float(dt), cov, names, flags, type(user).__qualname__)


def python_sensor(user: Any) -> PySensor:
    """A measurement model written in Python as the library's own (``EKF().update(belief,
    z, python_sensor(mine))``)."""
    names = tuple(user.names)
    flags = tuple(bool(a) for a in getattr(user, "angular", (False,) * len(names)))
    cov = np.array(user.noise_cov, dtype=np.float64)
    return PySensor(user, cov, names, flags, type(user).__qualname__)

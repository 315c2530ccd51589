"""The checks a scenario's fields go through: each raises a ScenarioError that names
the dotted field, what was expected and what came
(``sensors[0].every: expected a positive integer, got 0``). ``Errors`` collects
the errors of independent parts, so ``validate`` can list them all.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import numpy as np

from beliefsim.errors import ScenarioError, ScenarioErrors

T = TypeVar("T")
Matrix = tuple[tuple[float, ...], ...]
Vector = tuple[float, ...]


def describe(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        text = repr(list(value))
        return text if len(text) <= 60 else f"a list of {len(value)} items"
    return repr(value)


def fail(path: str, expected: str, value: Any) -> ScenarioError:
    return ScenarioError(path, f"expected {expected}, got {describe(value)}")


def table(
    raw: Any, path: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> dict[str, Any]:
    if not isinstance(raw, Mapping):
        raise fail(path, "a table", raw)
    allowed = set(required) | set(optional)
    errors = []
    for key in raw:
        if key not in allowed:
            where = f"{path}.{key}" if path else key
            errors.append(
                ScenarioError(where, f"unknown key (allowed: {', '.join(sorted(allowed))})")
            )
    for key in required:
        if key not in raw:
            where = f"{path}.{key}" if path else key
            errors.append(ScenarioError(where, "missing required key"))
    if errors:
        raise errors[0] if len(errors) == 1 else ScenarioErrors(errors)
    return dict(raw)


class Errors:
    """Collects the ScenarioErrors of independent parts of a file (validate lists them all).

    ``part(fn, *args)`` is fn(*args), or None after recording what it raised.
    """

    def __init__(self) -> None:
        self.errors: list[ScenarioError] = []

    def part(self, fn: Callable[..., T], *args: Any) -> T | None:
        try:
            return fn(*args)
        except ScenarioErrors as e:
            self.errors.extend(e.errors)
        except ScenarioError as e:
            self.errors.append(e)
        return None

    def raise_any(self) -> None:
        if len(self.errors) == 1:
            raise self.errors[0]
        if self.errors:
            raise ScenarioErrors(self.errors)


def number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(path, "a number", value)
    x = float(value)
    if not math.isfinite(x):
        raise fail(path, "a finite number", value)
    return x


def positive(value: Any, path: str) -> float:
    x = number(value, path)
    if x <= 0.0:
        raise fail(path, "a positive number", value)
    return x


def positive_int(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise fail(path, "a positive integer", value)
    return int(value)


def seed_value(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise fail(path, "a non-negative integer", value)
    return int(value)


def flag(value: Any, path: str) -> bool:
    if not isinstance(value, bool):
        raise fail(path, "true or false", value)
    return value


def string(value: Any, path: str) -> str:
    if not isinstance(value, str):
        raise fail(path, "a string", value)
    return value


def choice(value: Any, path: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise fail(path, f"one of {', '.join(choices)}", value)
    return value


def vector(value: Any, path: str, length: int | None = None) -> Vector:
    if not isinstance(value, list | tuple):
        raise fail(
            path, "a list of numbers" if length is None else f"a list of {length} numbers", value
        )
    if length is not None and len(value) != length:
        raise fail(path, f"a list of {length} numbers", value)
    return tuple(number(v, f"{path}[{i}]") for i, v in enumerate(value))


def matrix(value: Any, path: str, shape: tuple[int | None, int | None]) -> Matrix:
    rows, cols = shape
    want = f"a {rows if rows is not None else 'm'}x{cols if cols is not None else 'n'} matrix"
    if not isinstance(value, list | tuple) or not value:
        raise fail(path, f"{want} (a list of rows)", value)
    if rows is not None and len(value) != rows:
        raise ScenarioError(path, f"expected {want}, got {len(value)} rows")
    out = []
    for i, row in enumerate(value):
        if not isinstance(row, list | tuple):
            raise fail(f"{path}[{i}]", "a row (a list of numbers)", row)
        width = cols if cols is not None else len(value[0])
        if len(row) != width:
            raise ScenarioError(path, f"expected {want}, got row {i} with {len(row)} entries")
        out.append(tuple(number(v, f"{path}[{i}][{j}]") for j, v in enumerate(row)))
    return tuple(out)


def covariance(value: Any, path: str, size: int) -> Matrix:
    M = matrix(value, path, (size, size))
    a = np.array(M)
    for i in range(size):
        if a[i, i] < 0.0:
            raise ScenarioError(
                f"{path}[{i}][{i}]", f"expected a non-negative variance, got {M[i][i]!r}"
            )
    scale = max(1.0, float(np.abs(a).max()))
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * scale):
        raise ScenarioError(path, "expected a symmetric covariance matrix, got an asymmetric one")
    lam = float(np.linalg.eigvalsh(a).min())
    if lam < -1e-12 * scale:
        raise ScenarioError(
            path,
            f"expected a positive semidefinite covariance, got smallest eigenvalue {lam:.6g}",
        )
    return M


def identifiers(
    t: Mapping[str, Any], path: str, count: int, default: tuple[str, ...]
) -> tuple[str, ...]:
    """A list of ``count`` distinct identifiers at ``path`` (or the default)."""
    key = path.rsplit(".", 1)[-1]
    raw = t.get(key, list(default))
    if not isinstance(raw, list) or len(raw) != count:
        raise fail(path, f"a list of {count} names", raw)
    out = tuple(string(v, f"{path}[{i}]") for i, v in enumerate(raw))
    for i, v in enumerate(out):
        if not v.isidentifier():
            raise fail(f"{path}[{i}]", "a name of letters, digits and _", v)
        if v in out[:i]:
            raise fail(f"{path}[{i}]", "distinct names", v)
    return out


def gate(value: Any, path: str) -> float:
    """A gate: the probability (0 < p < 1) whose chi-square quantile bounds the NIS."""
    p = number(value, path)
    if not 0.0 < p < 1.0:
        raise fail(path, "a probability between 0 and 1 (such as 0.999)", value)
    return p

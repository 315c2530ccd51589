"""Filters registered by name, so `--filter`, `compare` and `mc` need no special cases."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from beliefsim.errors import ScenarioError
from beliefsim.filters.base import Filter
from beliefsim.filters.ekf import EKF
from beliefsim.filters.kf import KF

#: A factory gets the filter's random stream (used by sampling filters such as a PF).
FilterFactory = Callable[[np.random.Generator], Filter]

_REGISTRY: dict[str, tuple[FilterFactory, bool]] = {}


def register(name: str, factory: FilterFactory, *, linear_only: bool = False) -> None:
    """Register ``factory`` under ``name``; ``linear_only`` filters need linear models."""
    _REGISTRY[name] = (factory, linear_only)


def names() -> tuple[str, ...]:
    """The registered filter names, sorted."""
    return tuple(sorted(_REGISTRY))


def is_linear_only(name: str) -> bool:
    """True for a filter that needs linear motion and sensor models (the KF)."""
    return _REGISTRY[name][1]


def make(name: str, rng: np.random.Generator) -> Filter:
    """A new filter registered as ``name``; ScenarioError for an unknown name."""
    try:
        factory, _ = _REGISTRY[name]
    except KeyError:
        raise ScenarioError(
            "filter.type", f"expected one of {', '.join(names())}, got {name!r}"
        ) from None
    return factory(rng)


register("kf", lambda rng: KF(), linear_only=True)
register("ekf", lambda rng: EKF())

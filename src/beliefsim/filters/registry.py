"""Filters registered by name, so `--filter`, `compare` and `mc` need no special cases."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from beliefsim.errors import ScenarioError
from beliefsim.filters.base import Filter
from beliefsim.filters.ekf import EKF
from beliefsim.filters.kf import KF

#: A factory gets the filter's random stream (used by sampling filters such as a PF)
#: and its options (``[filter]`` keys beyond the noise model, defaults filled in).
FilterFactory = Callable[[np.random.Generator, Mapping[str, float]], Filter]


@dataclass(frozen=True)
class Option:
    """A filter option: its default, its kind ("float", "positive", "int", "fraction"), help."""

    default: float
    kind: str
    help: str


_REGISTRY: dict[str, tuple[FilterFactory, bool, dict[str, Option]]] = {}


def register(
    name: str,
    factory: FilterFactory,
    *,
    linear_only: bool = False,
    options: Mapping[str, Option] | None = None,
) -> None:
    """Register ``factory`` under ``name``; ``linear_only`` filters need linear models."""
    _REGISTRY[name] = (factory, linear_only, dict(options or {}))


def options(name: str) -> dict[str, Option]:
    """The options filter ``name`` takes (empty for the KF and EKF)."""
    return dict(_REGISTRY[name][2])


def names() -> tuple[str, ...]:
    """The registered filter names, sorted."""
    return tuple(sorted(_REGISTRY))


def is_linear_only(name: str) -> bool:
    """True for a filter that needs linear motion and sensor models (the KF)."""
    return _REGISTRY[name][1]


def make(name: str, rng: np.random.Generator, params: Mapping[str, float] | None = None) -> Filter:
    """A new filter registered as ``name``; ScenarioError for an unknown name."""
    try:
        factory, _, opts = _REGISTRY[name]
    except KeyError:
        raise ScenarioError(
            "filter.type", f"expected one of {', '.join(names())}, got {name!r}"
        ) from None
    values = {k: o.default for k, o in opts.items()}
    values.update(params or {})
    return factory(rng, values)


def _ukf(rng: np.random.Generator, o: Mapping[str, float]) -> Filter:
    from beliefsim.filters.ukf import UKF  # imported when first made: start-up stays light

    return UKF(alpha=o["alpha"], beta=o["beta"], kappa=o["kappa"])


def _pf(rng: np.random.Generator, o: Mapping[str, float]) -> Filter:
    from beliefsim.filters.pf import PF

    return PF(rng, int(o["particles"]), o["resample_threshold"], int(o["cloud"]))


def _register_builtin() -> None:
    register("kf", lambda rng, o: KF(), linear_only=True)
    register("ekf", lambda rng, o: EKF())
    register(
        "ukf",
        _ukf,
        options={
            "alpha": Option(1.0, "positive", "sigma-point spread"),
            "beta": Option(2.0, "float", "prior knowledge of the distribution (2: Gaussian)"),
            "kappa": Option(0.0, "float", "secondary scaling"),
        },
    )
    register(
        "pf",
        _pf,
        options={
            "particles": Option(1000, "int", "number of particles"),
            "resample_threshold": Option(0.5, "fraction", "resample when ESS / N falls below"),
            "cloud": Option(200, "int", "particles kept per event in particles.npz"),
        },
    )


_register_builtin()

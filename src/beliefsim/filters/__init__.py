"""Filters behind one interface (filters.base.Filter), registered by name.

Public (``beliefsim.filters``): each takes a ``Belief`` and a model of
``beliefsim.models`` and returns the new belief and what the step did:

    belief, info = EKF().update(belief, z, sensor)  # info.innovation, .S, .K, .nis

``make("ukf", np.random.default_rng(0))`` builds any registered filter with its default
options (the UKF's alpha, beta, kappa; the particle filter's particles and its random
stream); ``UKF`` and ``PF`` are importable here too.
"""

from typing import Any

from beliefsim.filters.base import Belief, Filter, PredictInfo, UpdateInfo
from beliefsim.filters.ekf import EKF
from beliefsim.filters.kf import KF
from beliefsim.filters.registry import make, names

__all__ = ["EKF", "KF", "PF", "UKF", "Belief", "Filter", "PredictInfo", "UpdateInfo", "make",
           "names"]  # fmt: skip


def __getattr__(name: str) -> Any:  # UKF and PF on first use: start-up stays light
    if name == "UKF":
        from beliefsim.filters.ukf import UKF

        return UKF
    if name == "PF":
        from beliefsim.filters.pf import PF

        return PF
    raise AttributeError(f"module 'beliefsim.filters' has no attribute {name!r}")

"""Filters behind one interface (filters.base.Filter), registered by name."""

from beliefsim.filters.base import Belief, Filter, PredictInfo, UpdateInfo
from beliefsim.filters.ekf import EKF
from beliefsim.filters.kf import KF
from beliefsim.filters.registry import make, names

__all__ = ["EKF", "KF", "Belief", "Filter", "PredictInfo", "UpdateInfo", "make", "names"]

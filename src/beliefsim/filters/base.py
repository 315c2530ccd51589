"""The one filter interface: pure predict and update on beliefs.

A filter never advances the truth and never mutates its inputs: predict and
update take a belief and return a new belief plus an info record. Models travel
with each call, so one filter instance serves any motion model and any sensor at
any rate (ARCHITECTURE, "Conventions worth keeping").
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap
from beliefsim.models.base import MeasurementModel, MotionModel

Array = NDArray[np.float64]


def wrap_angular(x: Array, angular: tuple[bool, ...]) -> Array:
    """A copy of x with the components flagged in ``angular`` wrapped to [-pi, pi)."""
    if not any(angular):
        return x
    x = np.array(x, dtype=np.float64)
    for i, a in enumerate(angular):
        if a:
            x[..., i] = wrap(float(x[i])) if x.ndim == 1 else wrap(x[..., i])
    return x


def _readonly(a: Array) -> Array:
    a.setflags(write=False)
    return a


class Belief(NamedTuple):
    """A Gaussian belief: mean (n,) and covariance (n, n), both read-only.

    An immutable tuple (a NamedTuple: cheap to make on the per-step path).

    ``angular`` flags the components that are angles (wrapped to [-pi, pi));
    filters keep it and wrap those components of every mean they return.
    """

    mean: Array
    cov: Array
    angular: tuple[bool, ...] = ()
    #: a sampling filter's state: particles (N, n) and their log-weights (N,)
    particles: Array | None = None
    log_weights: Array | None = None

    @staticmethod
    def of(mean: Array, cov: Array, angular: tuple[bool, ...] = ()) -> Belief:
        """A belief holding read-only copies of ``mean`` and ``cov`` as float64."""
        return Belief(
            _readonly(np.array(mean, dtype=np.float64)),
            _readonly(np.array(cov, dtype=np.float64)),
            angular,
        )

    def evolve(self, mean: Array, cov: Array) -> Belief:
        """A new belief with the same angular flags; angular components of mean wrapped.

        Takes ownership of ``mean`` and ``cov`` (fresh arrays a filter just computed)
        and makes them read-only instead of copying them.
        """
        if True in self.angular:
            for i, a in enumerate(self.angular):
                if a:
                    mean[i] = wrap(float(mean[i]))
        mean.setflags(write=False)
        cov.setflags(write=False)
        return Belief(mean, cov, self.angular)


class PredictInfo:
    """What a predict did: the Jacobian F_x and the process covariance Q it used.

    Both are evaluated on first access from the prior belief's mean and the control
    (the values the filter linearised at), so a caller that does not look at them
    does not pay for building them on every step.
    """

    __slots__ = ("_motion", "_u", "_x")

    def __init__(self, motion: MotionModel, x: Array, u: Array) -> None:
        self._motion = motion
        self._x = x
        self._u = u

    @property
    def F(self) -> Array:
        return self._motion.F_x(self._x, self._u)

    @property
    def Q(self) -> Array:
        return self._motion.Q(self._x, self._u)


class UpdateInfo(NamedTuple):
    """What an update did (filterpy's per-step diagnostics).

    ``innovation`` nu = z - h(mu-) (angles wrapped), ``S`` its covariance, ``K`` the
    gain, ``nis`` = nu^T S^-1 nu. When the update was skipped, ``skipped`` says why,
    the belief is returned unchanged and nu, S, K are None, nis NaN.
    """

    z: Array
    z_hat: Array | None
    innovation: Array | None
    S: Array | None
    K: Array | None
    nis: float
    skipped: str | None = None
    #: something the filter did that changes results without skipping (a PF recovery)
    note: str | None = None

    @staticmethod
    def skip(z: Array, reason: str) -> UpdateInfo:
        return UpdateInfo(
            z=z, z_hat=None, innovation=None, S=None, K=None, nis=math.nan, skipped=reason
        )


class Filter(Protocol):
    """Every estimator: ``predict`` with a control, ``update`` with a measurement."""

    #: The name it is registered under ("kf", "ekf").
    name: str

    def predict(self, belief: Belief, u: Array, motion: MotionModel) -> tuple[Belief, PredictInfo]:
        """The prior after one motion step with control u (wheel rates, rad/s)."""
        ...

    def update(
        self, belief: Belief, z: Array, sensor: MeasurementModel
    ) -> tuple[Belief, UpdateInfo]:
        """The posterior after measurement z of ``sensor``."""
        ...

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


class StackUpdate(NamedTuple):
    """What an update of a stack of N runs did, per run: the posterior means (N, n) and
    covariances (N, n, n) (the prior's where not ``applied``), the predicted measurement
    z_hat (N, m), the innovation nu (N, m), its covariance S (N, m, m), the gain K
    (N, n, m) and the NIS (N,) (NaN where not applied). ``applied`` (N,) is False where
    the sensor cannot be linearised at the run's estimate or S is not positive definite.
    """

    mean: Array
    cov: Array
    z_hat: Array
    nu: Array
    S: Array
    K: Array
    nis: Array
    applied: NDArray[np.bool_]

    @staticmethod
    def where(
        ok: NDArray[np.bool_],
        prior: tuple[Array, Array],
        post: tuple[Array, Array],
        z_hat: Array,
        nu: Array,
        S: Array,
        K: Array,
        nis: Array,
    ) -> StackUpdate:
        """The posterior where ``ok``, the prior elsewhere."""
        return StackUpdate(
            mean=np.where(ok[:, None], post[0], prior[0]),
            cov=np.where(ok[:, None, None], post[1], prior[1]),
            z_hat=z_hat,
            nu=nu,
            S=S,
            K=K,
            nis=np.where(ok, nis, math.nan),
            applied=ok,
        )

    def one(self, belief: Belief, z: Array, reason: str) -> tuple[Belief, UpdateInfo]:
        """Run 0 of a stack of one as the one-run filter's (belief, info); ``reason``: why
        an update that was not applied was skipped."""
        if not self.applied[0]:
            return belief, UpdateInfo.skip(z, reason)
        out = belief.evolve(self.mean[0], self.cov[0])
        return out, UpdateInfo(
            z, self.z_hat[0], self.nu[0], self.S[0], self.K[0], float(self.nis[0])
        )

"""EKF-SLAM: the landmarks join the state (SPEC, "Build the map"), on a stack of runs.

The state of each run is the robot's (``r`` entries: the pose, then any bias), then
two entries (x, y) for each of the map's L landmark slots (the truth's map, or the
data's labels), so every run of a stack has the same shape (decision 0019). A slot
not placed yet holds mean 0 and zero rows and columns of P: every product below
leaves such rows zero (F P F^T and P H^T have zeros there, the gain too), so the
padded state gives the numbers of a state that grows as landmarks are placed.

predict:  the robot as the EKF's (mu_r- = f(mu_r, u), P_rr- = F P_rr F^T + Q), the
          robot-map cross-covariance P_rm- = F P_rm, the map unchanged.
place:    landmark j at its first sighting z from the inverse observation
          M = g(x_r, z) (``RangeBearing.place``): P_jj = G_x P_rr G_x^T + G_z R G_z^T,
          P_j,* = G_x P_r,*  (its cross-covariance with the robot and the map).
update:   the EKF's: nu = z (-) h(x_r, M_j), H = [dh/dx_r, 0.., dh/dM_j, 0..] with
          dh/dM_j = -dh/dp (a landmark sensor measures M - p), S = H P H^T + R, K by a
          Cholesky solve, the Joseph form (I - K H) P (I - K H)^T + K R K^T computed
          in that order on H's nonzero columns (no n^3 product).

First-estimates Jacobians (Huang, Mourikis and Roumeliotis 2008, ``first_estimates``):
every Jacobian with respect to a state is evaluated at that state's first estimate.
A landmark's is where it was placed; pose k's is its prior mu_k|k-1. The motion
Jacobian's heading column (for a model p' = p + R(theta) d(u), such as the
differential drive and odometry: dp'/dtheta = rot90(p' - p)) is then
rot90(p_k+1|k - p_k|k-1), instead of rot90(p_k+1|k - p_k|k).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap_components
from beliefsim.filters.base import Array, StackUpdate
from beliefsim.gaussian import cholesky_where, symmetrize
from beliefsim.models.base import MotionModel

#: ``filter.jacobians``: where the EKF linearises (the standard EKF: at the latest estimate)
JACOBIANS = ("standard", "first_estimates")


class LandmarkSensor(Protocol):
    """A sensor of a landmark's position relative to the robot, with the landmark as an
    argument (``models.sensors.RangeBearing``)."""

    @property
    def noise_cov(self) -> Array: ...
    @property
    def angular(self) -> tuple[bool, ...]: ...
    def h_at(self, x: Array, M: Array) -> Array: ...
    def H_at(self, x: Array, M: Array) -> Array: ...
    def residual(self, z: Array, z_hat: Array) -> Array: ...
    def place(self, x: Array, z: Array) -> tuple[Array, Array, Array]: ...


@dataclass(frozen=True)
class MapLayout:
    """Where things sit in the padded state: the robot's ``r`` entries, then ``slots``
    landmarks of two entries each; ``angular`` flags the robot's angles."""

    r: int
    slots: int
    angular: tuple[bool, ...]

    @property
    def n(self) -> int:
        return self.r + 2 * self.slots

    def at(self, j: int) -> slice:
        """The two entries of landmark slot j."""
        return slice(self.r + 2 * j, self.r + 2 * j + 2)

    @property
    def full_angular(self) -> tuple[bool, ...]:
        return self.angular + (False,) * (2 * self.slots)


def predict_stack(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    u: Array,
    motion: MotionModel,
    first_pose: Array | None = None,
) -> tuple[Array, Array]:
    """The prior of each run of a stack (means (N, n), covariances (N, n, n)) after one
    step with input u (p,). ``first_pose`` (N, 2): each run's previous prior position
    p_k|k-1, for the first-estimates Jacobian (None: the standard one)."""
    r = layout.r
    N = len(mean)
    xr = mean[:, :r]
    uu = np.broadcast_to(np.asarray(u, dtype=np.float64), (N, len(u)))
    head = motion.f(xr, uu)
    F = np.array(motion.F_x(xr, uu), dtype=np.float64)
    if first_pose is not None:
        F[:, 0, 2] = -(head[:, 1] - first_pose[:, 1])
        F[:, 1, 2] = head[:, 0] - first_pose[:, 0]
    Q = motion.Q(xr, uu)
    new_mean = mean.copy()
    new_mean[:, :r] = head
    new_cov = cov.copy()
    new_cov[:, :r, :r] = symmetrize(np.matmul(np.matmul(F, cov[:, :r, :r]), F.swapaxes(1, 2)) + Q)
    cross = np.matmul(F, cov[:, :r, r:])
    new_cov[:, :r, r:] = cross
    new_cov[:, r:, :r] = cross.swapaxes(1, 2)
    return new_mean, new_cov


def place_stack(
    layout: MapLayout, mean: Array, cov: Array, j: int, z: Array, sensor: LandmarkSensor
) -> tuple[Array, Array]:
    """Each run's state with landmark slot j placed from its first sighting z (N, m)."""
    M, Gx, Gz = sensor.place(mean[:, : layout.r], z)
    R = sensor.noise_cov
    return insert(layout, mean, cov, j, M, Gx, np.matmul(np.matmul(Gz, R), Gz.swapaxes(1, 2)))


def insert(
    layout: MapLayout, mean: Array, cov: Array, j: int, M: Array, Gx: Array, own: Array
) -> tuple[Array, Array]:
    """Each run's state with landmark slot j at M (N, 2): a landmark M = g(x_r, ...) whose
    error is G_x (N, 2, r) times the robot's plus an independent part of covariance
    ``own`` (N, 2, 2): P_jj = G_x P_rr G_x^T + own, P_j,* = G_x P_r,*."""
    r = layout.r
    at = layout.at(j)
    new_mean = mean.copy()
    new_mean[:, at] = M
    new_cov = cov.copy()
    cross = np.matmul(Gx, cov[:, :r, :])  # (N, 2, n): with the robot, the map, itself
    new_cov[:, at, :] = cross
    new_cov[:, :, at] = cross.swapaxes(1, 2)
    new_cov[:, at, at] = symmetrize(
        np.matmul(np.matmul(Gx, cov[:, :r, :r]), Gx.swapaxes(1, 2)) + own
    )
    return new_mean, new_cov


def landmark_update(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    j: int,
    z: Array,
    sensor: LandmarkSensor,
    first: tuple[Array, Array] | None = None,
) -> StackUpdate:
    """The EKF update of each run with a measurement z (N, m) of its landmark slot j
    (placed). ``first``: where the Jacobian is evaluated (the first estimates: the
    robot's prior of this step (N, r), the landmark where it was placed (N, 2)); None:
    at the current estimate, relinearised after each update."""
    r = layout.r
    at = layout.at(j)
    xr, Mj = mean[:, :r], mean[:, at]
    z_hat = sensor.h_at(xr, Mj)
    Hr = sensor.H_at(xr, Mj) if first is None else sensor.H_at(*first)
    Hs = np.concatenate([Hr, -Hr[:, :, :2]], axis=2)
    cols = np.r_[0:r, at.start : at.stop]
    nu = sensor.residual(np.asarray(z, dtype=np.float64), z_hat)
    return kalman_update_cols(layout, mean, cov, nu, z_hat, Hs, cols, sensor.noise_cov)


def kalman_update_cols(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    nu: Array,
    z_hat: Array,
    Hs: Array,
    cols: NDArray[np.intp],
    R: Array,
) -> StackUpdate:
    """The Kalman update of a stack whose H (N, m, n) is zero outside ``cols``: Hs (N, m,
    c) holds its columns there. S = H P H^T + R, a Cholesky solve for K = P H^T S^-1,
    mu + K nu (the robot's angles wrapped), the Joseph form on H's columns only:
    B = P - K (H P), P+ = B - (B H^T) K^T + K R K^T. Runs whose S is not positive
    definite keep their prior (``applied`` False)."""
    PHt = np.matmul(cov[:, :, cols], Hs.swapaxes(1, 2))  # (N, n, m)
    S = symmetrize(np.matmul(Hs, PHt[:, cols, :]) + R)
    L, ok = cholesky_where(S)
    # K^T = S^-1 (P H^T)^T by two triangular solves of each run's own factor
    Y = np.linalg.solve(L, PHt.swapaxes(1, 2))
    K: Array = np.asarray(np.linalg.solve(L.swapaxes(1, 2), Y), dtype=np.float64).swapaxes(1, 2)
    y = np.linalg.solve(L, nu[:, :, None])[:, :, 0]
    nis: Array = np.sum(y * y, axis=1)
    new_mean = mean + np.matmul(K, nu[:, :, None])[:, :, 0]
    wrap_components(new_mean, layout.full_angular)
    B = cov - np.matmul(K, PHt.swapaxes(1, 2))  # (I - K H) P, with H P = (P H^T)^T
    BHt = np.matmul(B[:, :, cols], Hs.swapaxes(1, 2))
    new_cov = symmetrize(
        B - np.matmul(BHt, K.swapaxes(1, 2)) + np.matmul(np.matmul(K, R), K.swapaxes(1, 2))
    )
    ok &= np.isfinite(nis)
    return StackUpdate.where(ok, (mean, cov), (new_mean, new_cov), z_hat, nu, S, K, nis)


def map_nees(layout: MapLayout, err: Array, cov: Array, placed: NDArray[np.bool_]) -> Array:
    """The NEES of the whole state of each run of a stack, over the robot and the placed
    landmarks: err (N, n) the error of the padded state, cov (N, n, n); NaN where P is
    not positive definite there (a Cholesky solve)."""
    slots = np.flatnonzero(placed).tolist()
    keep = np.array(
        [*range(layout.r), *(layout.r + 2 * j + i for j in slots for i in (0, 1))], dtype=np.intp
    )
    P = cov[:, keep[:, None], keep[None, :]]
    L, ok = cholesky_where(np.where(np.isfinite(P), P, 0.0))
    y = np.linalg.solve(L, err[:, keep, None])[:, :, 0]
    out: Array = np.where(ok, np.sum(y * y, axis=1), math.nan)
    return np.where(np.isfinite(out), out, math.nan)

"""UKF-SLAM: the unscented filter on the same padded state as EKF-SLAM (filters/slam.py),
on a stack of runs (decision 0026).

Each step transforms only the entries its function reads, with sigma points of their
joint (``ukf.sigma_points``: eigen-directions of the block, the filter's alpha, beta,
kappa), and carries the rest of the state by linear regression on them: an entry y
correlated with the block c is moved as E[y | c] moves, so its cross-covariance with
what the step computes is P_yc P_cc^+ P_c,out (P_cc^+ the pseudo-inverse: a block with
a zero direction, such as a start known exactly, moves nothing along it). The block's
size, and so the sigma points' spread, does not depend on how many landmarks the map
holds: the numbers are those of a state that grows as landmarks are placed.

predict:  the block is the robot's r entries with the process noise (r + n_w points
          in 2 (r + n_w) + 1 sigma points), as the one-run UKF's predict; the map's
          cross-covariance P_rm- = F* P_rm with F* = P_r-r P_rr^+, the regression's
          slope (the EKF's F for a linear motion).
place:    the block is the robot's entries with the sighting's noise (r + m): each sigma
          point's landmark M_i = g(x_i, z + n_i) (``RangeBearing.place``); the landmark's
          mean and P_jj from them, P_j,* = G* P_r,* with G* = P_Mr P_rr^+.
update:   the block is the robot's entries and those of the landmark measured (r + 2;
          a sensor of the robot alone: r), z_i = h(x_i, M_i), S = P_zz + R, P_xz by the
          regression, K = P_xz S^-1 by a Cholesky solve, mu + K nu, P - K S K^T.

A range-only landmark is placed by the same delayed fit as in EKF-SLAM (a least-squares
fix that rides on the pose, ``slam.place_fix``); standing still, the turn bias gets the
same scalar update (``slam.still_update``: linear, so the UKF's and the EKF's agree).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap_components
from beliefsim.filters.base import Array, StackUpdate
from beliefsim.filters.slam import (
    LandmarkSensor,
    MapLayout,
    PlacingSensor,
    insert,
    still_update,
)
from beliefsim.filters.ukf import (
    UKF,
    deviations,
    sigma_points,
    spread,
    transform,
    weighted_mean,
)
from beliefsim.gaussian import cholesky_where, noise_factor, psd_sqrt, symmetrize
from beliefsim.models.base import MotionModel


def _slope(P_out_c: Array, P_cc: Array) -> Array:
    """The regression's slope P_out,c P_cc^+ (N, o, c) of what a step computed on its
    block c, from the block's covariance P_cc (N, c, c)."""
    out: Array = np.matmul(P_out_c, np.linalg.pinv(P_cc, hermitian=True))
    return out


def predict_stack(
    layout: MapLayout, mean: Array, cov: Array, u: Array, motion: MotionModel, ukf: UKF
) -> tuple[Array, Array]:
    """Each run's prior (means (N, n), covariances (N, n, n)) after one step of input u."""
    r = layout.r
    w = ukf.weights(r + motion.nw)
    X, Y, head = transform(mean[:, :r], cov[:, :r, :r], u, motion, w)
    dy = deviations(Y, head, motion.residual)
    dx = X[..., :r] - mean[:, None, :r]
    wrap_components(dx, layout.angular)
    wrap_components(head, motion.angular)
    F = _slope(spread(dy, w.Wc, dx), cov[:, :r, :r])
    new_mean = mean.copy()
    new_mean[:, :r] = head
    new_cov = cov.copy()
    new_cov[:, :r, :r] = symmetrize(spread(dy, w.Wc, dy))
    cross = np.matmul(F, cov[:, :r, r:])
    new_cov[:, :r, r:] = cross
    new_cov[:, r:, :r] = cross.swapaxes(1, 2)
    standing = getattr(motion, "standing", None)
    if standing is not None and standing(np.asarray(u, dtype=np.float64)):
        return still_update(layout, new_mean, new_cov, u, motion)
    return new_mean, new_cov


def place_stack(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    j: int,
    z: Array,
    sensor: PlacingSensor,
    ukf: UKF,
) -> tuple[Array, Array]:
    """Each run's state with landmark slot j placed from its first sighting z (N, m)."""
    r = layout.r
    R = np.asarray(sensor.noise_cov, dtype=np.float64)
    m = len(R)
    N = len(mean)
    w = ukf.weights(r + m)
    root = np.zeros((N, r + m, r + m))
    root[:, :r, :r] = psd_sqrt(cov[:, :r, :r])
    root[:, r:, r:] = noise_factor(R)
    X = sigma_points(np.concatenate([mean[:, :r], np.asarray(z, dtype=np.float64)], axis=1),
                     root, w.gamma)  # fmt: skip
    points = X.shape[1]
    M = sensor.place(X[..., :r].reshape(N * points, r), X[..., r:].reshape(N * points, m))[0]
    M = M.reshape(N, points, 2)
    M_mean = np.matmul(w.Wm, M)
    dM = M - M_mean[:, None, :]
    dx = X[..., :r] - mean[:, None, :r]
    wrap_components(dx, layout.angular)
    G = _slope(spread(dM, w.Wc, dx), cov[:, :r, :r])
    P_MM = symmetrize(spread(dM, w.Wc, dM))
    own = P_MM - np.matmul(np.matmul(G, cov[:, :r, :r]), G.swapaxes(1, 2))
    return insert(layout, mean, cov, j, M_mean, G, own)


def update_block(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    cols: NDArray[np.intp],
    h: Callable[[Array], Array],
    residual: Callable[[Array, Array], Array],
    R: Array,
    z: Array,
    ukf: UKF,
) -> StackUpdate:
    """The unscented update of each run with a measurement z (N, m) = h(x[cols]) + n."""
    c = len(cols)
    w = ukf.weights(c)
    sub_mean = mean[:, cols]
    sub_cov = cov[:, cols[:, None], cols[None, :]]
    angular = tuple(layout.full_angular[i] for i in cols.tolist())
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        X = sigma_points(sub_mean, psd_sqrt(sub_cov), w.gamma)
        Z = np.asarray(h(X), dtype=np.float64)
        z_hat = weighted_mean(Z, w.Wm, residual)
        dz = deviations(Z, z_hat, residual)
        dx = X - sub_mean[:, None, :]
        wrap_components(dx, angular)
        S = symmetrize(spread(dz, w.Wc, dz) + R)
        P_cz = spread(dx, w.Wc, dz)
        Pxz = np.matmul(cov[:, :, cols], _slope(P_cz.swapaxes(1, 2), sub_cov).swapaxes(1, 2))
        Pxz[:, cols, :] = P_cz  # the block's own, as computed
        L, ok = cholesky_where(S)
        Kt = np.linalg.solve(L.swapaxes(1, 2), np.linalg.solve(L, Pxz.swapaxes(1, 2)))
        K = np.asarray(Kt, dtype=np.float64).swapaxes(1, 2)
        nu = residual(np.asarray(z, dtype=np.float64), z_hat)
        y = np.linalg.solve(L, nu[:, :, None])[:, :, 0]
        nis: Array = np.sum(y * y, axis=1)
        post = mean + np.matmul(K, nu[:, :, None])[:, :, 0]
        P = symmetrize(cov - np.matmul(np.matmul(K, S), K.swapaxes(1, 2)))
    wrap_components(post, layout.full_angular)
    ok &= np.isfinite(nis)
    return StackUpdate.where(ok, (mean, cov), (post, P), z_hat, nu, S, K, nis)


def landmark_update(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    j: int,
    z: Array,
    sensor: LandmarkSensor,
    ukf: UKF,
) -> StackUpdate:
    """The unscented update of each run with a measurement z (N, m) of its placed slot j."""
    r = layout.r
    at = layout.at(j)
    cols = np.r_[0:r, at.start : at.stop].astype(np.intp)

    def h(X: Array) -> Array:
        N, points, c = X.shape
        flat = X.reshape(N * points, c)
        out: Array = sensor.h_at(flat[:, :r], flat[:, r:]).reshape(N, points, -1)
        return out

    return update_block(layout, mean, cov, cols, h, sensor.residual, sensor.noise_cov, z, ukf)

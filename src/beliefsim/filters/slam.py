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

from beliefsim.angles import wrap, wrap_components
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


class PlacingSensor(LandmarkSensor, Protocol):
    """A landmark sensor that places a landmark from one sighting (range/bearing)."""

    def place(self, x: Array, z: Array) -> tuple[Array, Array, Array]: ...


@dataclass(frozen=True)
class MapLayout:
    """Where things sit in the padded state: the robot's ``r`` entries, then ``slots``
    landmarks of two entries each, then ``anchors`` rays of three entries each (a
    bearing-only landmark's first sighting, below); ``angular`` flags the robot's angles."""

    r: int
    slots: int
    angular: tuple[bool, ...]
    anchors: int = 0

    @property
    def n(self) -> int:
        return self.r + 2 * self.slots + 3 * self.anchors

    def at(self, j: int) -> slice:
        """The two entries of landmark slot j."""
        return slice(self.r + 2 * j, self.r + 2 * j + 2)

    def anchor_at(self, j: int) -> slice:
        """The three entries (x, y, direction) of anchor slot j."""
        start = self.r + 2 * self.slots + 3 * j
        return slice(start, start + 3)

    @property
    def full_angular(self) -> tuple[bool, ...]:
        return self.angular + (False,) * (2 * self.slots) + (False, False, True) * self.anchors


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
    standing = getattr(motion, "standing", None)
    if standing is not None and standing(np.asarray(u, dtype=np.float64)):
        return still_update(layout, new_mean, new_cov, u, motion)
    return new_mean, new_cov


def still_update(
    layout: MapLayout, mean: Array, cov: Array, u: Array, motion: MotionModel
) -> tuple[Array, Array]:
    """The turn read while standing still, as a measurement of the odometry's turn bias
    (models/turn_bias.py, state 3): a scalar Kalman update of each run's whole state."""
    z, dz_db, var = motion.still_measurement(np.asarray(u, dtype=np.float64))  # type: ignore[attr-defined]
    N = len(mean)
    b = mean[:, 3]
    nu = (z - dz_db * b)[:, None]
    Hs = np.full((N, 1, 1), dz_db)
    out = kalman_update_cols(layout, mean, cov, nu, (dz_db * b)[:, None], Hs,
                             np.array([3], dtype=np.intp), np.array([[var]]))  # fmt: skip
    return out.mean, out.cov


def place_stack(
    layout: MapLayout, mean: Array, cov: Array, j: int, z: Array, sensor: PlacingSensor
) -> tuple[Array, Array]:
    """Each run's state with landmark slot j placed from its first sighting z (N, m)."""
    M, Gx, Gz = sensor.place(mean[:, : layout.r], z)
    R = sensor.noise_cov
    return insert(layout, mean, cov, j, M, Gx, np.matmul(np.matmul(Gz, R), Gz.swapaxes(1, 2)))


def insert(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    j: int,
    M: Array,
    Gx: Array,
    own: Array,
    cols: NDArray[np.intp] | None = None,
) -> tuple[Array, Array]:
    """Each run's state with landmark slot j at M (N, 2): a landmark M = g(x_c, ...) whose
    error is G_x (N, 2, c) times that of the state's entries ``cols`` (None: the robot's
    r) plus an independent part of covariance ``own`` (N, 2, 2):
    P_jj = G_x P_cc G_x^T + own, P_j,* = G_x P_c,*."""
    c = np.arange(layout.r) if cols is None else cols
    at = layout.at(j)
    new_mean = mean.copy()
    new_mean[:, at] = M
    new_cov = cov.copy()
    cross = np.matmul(Gx, cov[:, c, :])  # (N, 2, n): with the robot, the map, itself
    new_cov[:, at, :] = cross
    new_cov[:, :, at] = cross.swapaxes(1, 2)
    new_cov[:, at, at] = symmetrize(
        np.matmul(np.matmul(Gx, cov[:, c[:, None], c[None, :]]), Gx.swapaxes(1, 2)) + own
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


# -- range-only landmarks: a delayed initialisation (decision 0020)

#: When a range-only landmark is placed: after MIN_SIGHTINGS buffered sightings, tried
#: on every TRY_EVERY-th new one; the robot's positions at them must spread at least
#: MIN_SPREAD m (standard deviation along their minor axis: not a line, whose mirror
#: image fits as well); the least-squares fit's best minimum must beat every other one
#: more than 2 m away by MIRROR_CHI2 (chi-square units), and its largest standard
#: deviation be at most MAX_SD m. The fit starts from STARTS points on a circle about the
#: positions (radius: the median range) and uses a Huber loss at HUBER sigmas.
MIN_SIGHTINGS = 20
TRY_EVERY = 5
MIN_SPREAD = 2.0
MIRROR_CHI2 = 25.0
MAX_SD = 5.0
STARTS = 16
HUBER = 2.0


@dataclass(frozen=True)
class RangeFix:
    """A landmark located from buffered ranges: M (2,), its least-squares covariance P_LS
    (2, 2), and dM/d(bias), dM/d(scale) (2,) with the positions held."""

    M: Array
    cov: Array
    d_bias: Array
    d_scale: Array


def locate_from_ranges(
    positions: Array, z: Array, bias: float, scale: float, sigma: float
) -> RangeFix | str:
    """Where ranges z (S,) from the robot's estimated positions (S, 2) put a landmark, for
    a sensor z = (1 + scale) |M - p| + bias + n, n of standard deviation ``sigma``; or why
    not yet (a string): the rule above."""
    from scipy.optimize import least_squares

    if len(z) < MIN_SIGHTINGS:
        return f"{len(z)} sightings, below {MIN_SIGHTINGS}"
    spread = math.sqrt(max(float(np.linalg.eigvalsh(np.cov(positions.T))[0]), 0.0))
    if spread < MIN_SPREAD:
        return f"the positions spread {spread:.2f} m across, below {MIN_SPREAD:g} m"
    k = 1.0 + scale
    zc = (z - bias) / k
    sig = sigma / k

    def res(M: Array) -> Array:
        out: Array = (np.hypot(M[0] - positions[:, 0], M[1] - positions[:, 1]) - zc) / sig
        return out

    def jac(M: Array) -> Array:
        d = M[None, :] - positions
        r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        out: Array = d / r[:, None] / sig
        return out

    centre = positions.mean(axis=0)
    radius = max(float(np.median(zc)), 1.0)
    fits = []
    for a in np.linspace(0.0, 2.0 * math.pi, STARTS, endpoint=False):
        start = centre + radius * np.array([math.cos(a), math.sin(a)])
        fit = least_squares(res, start, jac=jac, method="trf", loss="huber", f_scale=HUBER)
        fits.append((2.0 * float(fit.cost), fit.x))
    fits.sort(key=lambda f: f[0])
    best, M = fits[0]
    others = [c for c, x in fits[1:] if np.hypot(*(x - M)) > 2.0]
    if others and others[0] - best < MIRROR_CHI2:
        return f"a second solution fits within {others[0] - best:.1f} of chi-square"
    d = M[None, :] - positions
    r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    inl = np.abs((k * r + bias - z) / sigma) < 3.0
    J = k * d[inl] / r[inl, None] / sigma
    P_ls = np.linalg.inv(J.T @ J)
    sd = math.sqrt(float(np.linalg.eigvalsh(P_ls)[-1]))
    if sd > MAX_SD:
        return f"the fit's standard deviation {sd:.2f} m is above {MAX_SD:g} m"
    d_bias = -P_ls @ (J.T @ (np.ones(int(inl.sum())) / sigma))
    d_scale = -P_ls @ (J.T @ (r[inl] / sigma))
    return RangeFix(M, P_ls, d_bias, d_scale)


def place_fix(
    layout: MapLayout,
    mean: Array,
    cov: Array,
    j: int,
    fix: RangeFix,
    bias_state: int | None,
    scale_state: int | None,
) -> tuple[Array, Array]:
    """One run's state (1, n) with landmark slot j placed at a RangeFix: its error is the
    current position's, plus the rotation a heading error gives it about the robot, plus
    its sensitivity to the bias and scale estimates, plus the fit's own (P_LS): so the
    map rides on the current pose, and P_j,* = A P_r,* with A = [I2, J_theta, dM/db, dM/ds]."""
    x = mean[0]
    M = fix.M
    A = np.zeros((1, 2, layout.r))
    A[0, :, :2] = np.eye(2)
    A[0, :, 2] = [-(M[1] - x[1]), M[0] - x[0]]
    if bias_state is not None:
        A[0, :, bias_state] = fix.d_bias
    if scale_state is not None:
        A[0, :, scale_state] = fix.d_scale
    return insert(layout, mean, cov, j, M[None], A, fix.cov[None])


# -- bearing-only landmarks: an anchored, delayed initialisation (decision 0028)

#: When a bearing-only landmark is placed (the constrained initialisation of Bailey
#: 2003): its first sighting joins the state as an anchor, the ray a = (x, y, theta + b)
#: from the robot's pose then, with that pose's error (and its correlations) and the
#: bearing's noise on its direction. A later sighting from the robot's pose x_k crosses
#: that ray at M. It is placed there once the rays cross at MIN_PARALLAX rad or more,
#: M lies at least MIN_DEPTH m ahead of both sightings, and M's standard deviation along
#: the current ray (relative to the robot: the triangulation's own depth error) is at most
#: MAX_DEPTH_SD times its distance: the linearised crossing is then close to Gaussian.
#: The anchor then leaves the state; the sightings in between are not used.
MIN_PARALLAX = math.radians(3.0)
MIN_DEPTH = 0.1
MAX_DEPTH_SD = 0.15


def anchor_stack(
    layout: MapLayout, mean: Array, cov: Array, j: int, beta: Array, var: float
) -> tuple[Array, Array]:
    """Each run's state with anchor slot j set from a first sighting of bearing beta (N,)
    and variance var: a = (x, y, theta + beta); its error is the pose's plus the
    bearing's noise on its direction: P_aa = P_pp + diag(0, 0, var), P_a,* = P_p,*."""
    at = layout.anchor_at(j)
    new_mean = mean.copy()
    new_mean[:, at] = mean[:, :3]
    new_mean[:, at.start + 2] = wrap(mean[:, 2] + beta)
    new_cov = cov.copy()
    new_cov[:, at, :] = cov[:, :3, :]
    new_cov[:, :, at] = cov[:, :, :3]
    new_cov[:, at, at] = cov[:, :3, :3]
    new_cov[:, at.start + 2, at.start + 2] += var
    return new_mean, new_cov


def drop_anchor(layout: MapLayout, mean: Array, cov: Array, j: int) -> tuple[Array, Array]:
    """Each run's state without anchor slot j (marginalised: its rows and columns zero)."""
    at = layout.anchor_at(j)
    new_mean, new_cov = mean.copy(), cov.copy()
    new_mean[:, at] = 0.0
    new_cov[:, at, :] = 0.0
    new_cov[:, :, at] = 0.0
    return new_mean, new_cov


@dataclass(frozen=True)
class Crossing:
    """Where the ray of a bearing from the robot crosses an anchor's: M (2,), dM/d(anchor)
    (2, 3), dM/dx (2, r) at the robot's state, dM/d(bearing) (2,), M's distances along
    the anchor's ray and the robot's, and the angle between the rays (rad)."""

    M: Array
    G_anchor: Array
    G_x: Array
    G_bearing: Array
    depth_anchor: float
    depth: float
    parallax: float


def cross_rays(anchor: Array, x: Array, beta: float) -> Crossing:
    """The crossing of the ray anchor = (x_a, y_a, phi_a) and the ray from robot state x
    (r,) at bearing beta (phi = theta + beta). M solves n_a . (M - p_a) = 0 and
    n . (M - p) = 0 (n: each ray's normal), so with N = [n_a; n] its Jacobians are
    N^-1 [n_a, d_a; 0, 0] (the anchor), N^-1 [0, 0; n, d] (the pose) and N^-1 [0; d]
    (the bearing), d_a and d the depths along each ray."""
    pa, phi_a = anchor[:2], float(anchor[2])
    phi = float(x[2]) + beta
    ua = np.array([math.cos(phi_a), math.sin(phi_a)])
    u = np.array([math.cos(phi), math.sin(phi)])
    na, n = np.array([-ua[1], ua[0]]), np.array([-u[1], u[0]])
    s = float(ua[0] * u[1] - ua[1] * u[0])  # sin(phi - phi_a)
    w = x[:2] - pa
    d_a = float(w[0] * u[1] - w[1] * u[0]) / s if s else math.inf
    d = float(w[0] * ua[1] - w[1] * ua[0]) / s if s else math.inf
    M = pa + d_a * ua
    N_inv = np.linalg.inv(np.array([na, n])) if s else np.full((2, 2), math.nan)
    Gx = np.zeros((2, len(x)))
    Gx[:, :3] = N_inv @ np.array([[0.0, 0.0, 0.0], [n[0], n[1], d]])
    return Crossing(
        M=M,
        G_anchor=N_inv @ np.array([[na[0], na[1], d_a], [0.0, 0.0, 0.0]]),
        G_x=Gx,
        G_bearing=N_inv @ np.array([0.0, d]),
        depth_anchor=d_a,
        depth=d,
        parallax=abs(float(wrap(phi - phi_a))),
    )


def place_from_bearings(
    layout: MapLayout, mean: Array, cov: Array, j: int, beta: float, var: float
) -> tuple[Array, Array] | str:
    """One run's state (1, n) with landmark slot j placed where the ray of bearing beta
    (variance var) from the robot crosses anchor j's, the anchor then dropped; or why not
    yet (a string): the rule above. P_jj = G P_cc G^T + var g g^T and P_j,* = G P_c,*
    over the robot's and the anchor's entries c."""
    r = layout.r
    at = layout.anchor_at(j)
    c = cross_rays(mean[0, at], mean[0, :r], beta)
    par = min(c.parallax, math.pi - c.parallax)
    if par < MIN_PARALLAX:
        least = math.degrees(MIN_PARALLAX)
        return f"the rays cross at {math.degrees(par):.1f} degrees, below {least:g}"
    if not (c.depth_anchor >= MIN_DEPTH and c.depth >= MIN_DEPTH):
        return "the rays do not meet ahead of both sightings"
    cols = np.r_[0:r, at.start : at.stop]
    G = np.concatenate([c.G_x, c.G_anchor], axis=1)
    own = var * np.outer(c.G_bearing, c.G_bearing)
    # the depth error relative to the robot: M - p's along the ray
    G_rel = G.copy()
    G_rel[:, :2] -= np.eye(2)
    u = (c.M - mean[0, :2]) / c.depth
    g = u @ G_rel
    P_cc = cov[0][cols[:, None], cols[None, :]]
    sd = math.sqrt(max(float(g @ P_cc @ g + var * (u @ c.G_bearing) ** 2), 0.0))
    if not sd <= MAX_DEPTH_SD * c.depth:
        return (f"its depth's standard deviation {sd:.2f} m is above {MAX_DEPTH_SD:g} of its "
                f"{c.depth:.2f} m")  # fmt: skip
    placed = insert(layout, mean, cov, j, c.M[None], G[None], own[None], cols)
    return drop_anchor(layout, *placed, j)

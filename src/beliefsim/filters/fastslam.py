"""FastSLAM 1.0 (Montemerlo, Thrun, Koller and Wegbreit 2002): the particle filter on the
robot's path, one small EKF per landmark per particle, on a stack of runs (decision 0027).

Each particle i holds a robot state x_i (pose and any bias) and, for each landmark slot
j placed, a landmark mean M_ij and covariance C_ij (2 x 2): given the path, the landmarks
are independent, so their EKFs are too.

predict:  each particle moved by the motion with process noise from the filter's stream
          (the particle filter's own ``predict_stack``); standing still, the turn read
          weighs the particles by its likelihood (the turn bias is part of each x_i).
place:    at a landmark's first sighting z, every particle's M_ij = g(x_i, z) (the
          inverse observation), C_ij = G_z R G_z^T; the weights unchanged. A range-only
          landmark: EKF-SLAM's delayed fix from the mixture's path (decision 0020),
          carried onto each particle's pose (``place_fix``).
update:   each particle's EKF of its landmark: z_i = h(x_i, M_ij), H = dh/dM at
          (x_i, M_ij), S_i = H C_ij H^T + R, K_i = C_ij H^T S_i^-1, M_ij + K_i nu_i, the
          Joseph form for C_ij; the weight multiplied by N(nu_i; 0, S_i) (log space,
          normalised by the log-sum-exp; every weight zero or undefined: uniform, and the
          update says so); systematic resampling when the effective sample size falls
          below ``resample_threshold`` N, the landmark EKFs going with their particles.

What is recorded (the padded state of EKF-SLAM, decision 0019): the weighted mean of
the particles (heading by its circular mean) and of their landmarks, and the
covariance of the mixture: the weighted spread of the particles' whole states plus the
weighted mean of their landmark covariances. The innovation and its NIS are the
mixture's too: z_hat the particles' weighted mean prediction, S = their spread plus the
weighted mean of S_i; the gate compares that NIS with its bound before anything moves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from beliefsim.filters.pf import PF, moments, systematic_resample
from beliefsim.filters.slam import LandmarkSensor, MapLayout, PlacingSensor, RangeFix
from beliefsim.gaussian import cholesky_where, symmetrize
from beliefsim.models.base import MotionModel

Array = NDArray[np.float64]

RECOVERED = "every particle weight was zero or undefined: weights reset to uniform"


@dataclass
class Particles:
    """The FastSLAM state of N runs of P particles: robot states X (N, P, r), log-weights
    (N, P), landmark means LM (N, P, L, 2) and covariances LC (N, P, L, 2, 2)."""

    X: Array
    logw: Array
    LM: Array
    LC: Array

    @classmethod
    def start(cls, pf: PF, mean: Array, cov: Array, slots: int,
              rngs: Sequence[np.random.Generator]) -> Particles:  # fmt: skip
        """Each run's prior drawn as the particle filter draws it; no landmark placed."""
        X, logw = pf.initial_stack(mean, cov, rngs)
        N, P = logw.shape
        return cls(X, logw, np.zeros((N, P, slots, 2)), np.zeros((N, P, slots, 2, 2)))

    def grown(self, slots: int) -> Particles:
        """Room for ``slots`` landmark slots (the new ones not placed)."""
        N, P, L = self.LM.shape[:3]
        LM, LC = np.zeros((N, P, slots, 2)), np.zeros((N, P, slots, 2, 2))
        LM[:, :, :L], LC[:, :, :L] = self.LM, self.LC
        return Particles(self.X, self.logw, LM, LC)


def predict(
    parts: Particles, u: Array, motion: MotionModel, pf: PF, rngs: Sequence[np.random.Generator]
) -> tuple[Particles, NDArray[np.bool_]]:
    """Every particle moved one step; standing still, weighed by the turn read (models/
    turn_bias.py). Also which runs had every weight zero or undefined (reset)."""
    X = pf.predict_stack(parts.X, u, motion, rngs)
    moved = Particles(X, parts.logw, parts.LM, parts.LC)
    standing = getattr(motion, "standing", None)
    if standing is not None and standing(np.asarray(u, dtype=np.float64)):
        z, dz_db, var = motion.still_measurement(np.asarray(u, dtype=np.float64))  # type: ignore[attr-defined]
        d = z - dz_db * X[..., 3]
        return reweigh(moved, -0.5 * d * d / var, pf, rngs)
    return moved, np.zeros(len(X), dtype=bool)


def place(parts: Particles, j: int, z: Array, sensor: PlacingSensor) -> Particles:
    """Every particle's landmark j placed from the sighting z (N, m) of its run."""
    N, P, r = parts.X.shape
    zz = np.broadcast_to(np.asarray(z, dtype=np.float64)[:, None, :], (N, P, z.shape[-1]))
    M, _, Gz = sensor.place(parts.X.reshape(N * P, r), zz.reshape(N * P, -1))
    C = np.matmul(np.matmul(Gz, sensor.noise_cov), Gz.swapaxes(1, 2))
    LM, LC = parts.LM.copy(), parts.LC.copy()
    LM[:, :, j], LC[:, :, j] = M.reshape(N, P, 2), symmetrize(C).reshape(N, P, 2, 2)
    return Particles(parts.X, parts.logw, LM, LC)


def place_fix(
    parts: Particles,
    j: int,
    fix: RangeFix,
    robot: Array,
    bias_state: int | None,
    scale_state: int | None,
) -> Particles:
    """Every particle's landmark j placed from a range-only fix (``slam.locate_from_ranges``
    on the mixture's positions, robot (N, r) its mean): the fix rides on each particle's
    pose as EKF-SLAM's rides on the estimate (``slam.place_fix``): M_i = p_i + R(theta_i -
    theta) (M - p) + dM/db (b_i - b) + dM/ds (s_i - s), C_i the fit's own P_LS."""
    X = parts.X
    d = fix.M[None, :] - robot[:, None, :2]  # (N, 1, 2)
    a = X[..., 2] - robot[:, None, 2]
    c, s = np.cos(a), np.sin(a)
    M = X[..., :2] + np.stack([c * d[..., 0] - s * d[..., 1], s * d[..., 0] + c * d[..., 1]], -1)
    for state, dM in ((bias_state, fix.d_bias), (scale_state, fix.d_scale)):
        if state is not None:
            M = M + (X[..., state] - robot[:, None, state])[..., None] * dM
    LM, LC = parts.LM.copy(), parts.LC.copy()
    LM[:, :, j], LC[:, :, j] = M, fix.cov
    return Particles(parts.X, parts.logw, LM, LC)


@dataclass
class Innovation:
    """A measurement of landmark j, per particle (N, P, ...) and as the mixture (N, ...):
    the particles' predictions z_i, innovations nu_i, S_i and the gains K_i; the mixture's
    z_hat, nu, S and NIS (NaN where S has no Cholesky factor)."""

    z_i: Array
    nu_i: Array
    S_i: Array
    K_i: Array
    H_i: Array
    z_hat: Array
    nu: Array
    S: Array
    nis: Array


def innovation(parts: Particles, j: int, z: Array, sensor: LandmarkSensor) -> Innovation:
    """What a measurement z (N, m) of landmark j says to each particle, and to the mixture."""
    N, P, r = parts.X.shape
    x = parts.X.reshape(N * P, r)
    M = parts.LM[:, :, j].reshape(N * P, 2)
    C = parts.LC[:, :, j].reshape(N * P, 2, 2)
    R = np.asarray(sensor.noise_cov, dtype=np.float64)
    m = len(R)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        Z = np.asarray(sensor.h_at(x, M), dtype=np.float64).reshape(N, P, m)
        H = -np.asarray(sensor.H_at(x, M), dtype=np.float64)[:, :, :2]  # dh/dM = -dh/dp
        S_i = symmetrize(np.matmul(np.matmul(H, C), H.swapaxes(1, 2)) + R)
        L, _ = cholesky_where(S_i)
        CHt = np.matmul(C, H.swapaxes(1, 2))
        K = np.linalg.solve(L.swapaxes(1, 2), np.linalg.solve(L, CHt.swapaxes(1, 2)))
        zz = np.broadcast_to(np.asarray(z, dtype=np.float64)[:, None, :], Z.shape).copy()
        nu_i = sensor.residual(zz, Z)
        w = np.exp(parts.logw)
        z_hat, spread = moments(Z, w, sensor.angular)
        S = symmetrize(spread + np.einsum("np,npij->nij", w, S_i.reshape(N, P, m, m)))
        nu = sensor.residual(np.asarray(z, dtype=np.float64), z_hat)
        Ls, ok = cholesky_where(S)
        y = np.linalg.solve(Ls, nu[..., None])[..., 0]
        nis = np.where(ok, np.sum(y * y, axis=1), math.nan)
    return Innovation(
        z_i=Z, nu_i=nu_i, S_i=S_i.reshape(N, P, m, m),
        K_i=np.asarray(K, dtype=np.float64).swapaxes(1, 2).reshape(N, P, 2, m),
        H_i=H.reshape(N, P, m, 2), z_hat=z_hat, nu=nu, S=S, nis=nis,
    )  # fmt: skip


def update(
    parts: Particles,
    j: int,
    inn: Innovation,
    sensor: LandmarkSensor,
    pf: PF,
    rngs: Sequence[np.random.Generator],
) -> tuple[Particles, NDArray[np.bool_]]:
    """Each particle's landmark EKF updated and its weight multiplied by N(nu_i; 0, S_i),
    then resampled where the effective sample size falls below the threshold. Also which
    runs had every weight zero or undefined (reset to uniform)."""
    R = np.asarray(sensor.noise_cov, dtype=np.float64)
    K, H, nu = inn.K_i, inn.H_i, inn.nu_i
    LM, LC = parts.LM.copy(), parts.LC.copy()
    C = LC[:, :, j]
    LM[:, :, j] = LM[:, :, j] + np.matmul(K, nu[..., None])[..., 0]
    A = np.eye(2) - np.matmul(K, H)
    LC[:, :, j] = symmetrize(
        np.matmul(np.matmul(A, C), A.swapaxes(-1, -2))
        + np.matmul(np.matmul(K, R), K.swapaxes(-1, -2))
    )
    loglik = gaussian_loglik(inn.nu_i, inn.S_i)
    return reweigh(Particles(parts.X, parts.logw, LM, LC), loglik, pf, rngs)


def gaussian_loglik(nu: Array, S: Array) -> Array:
    """log N(nu; 0, S) up to its constant, per particle: nu (N, P, m), S (N, P, m, m)
    (-inf where S has no Cholesky factor)."""
    N, P, m = nu.shape
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        L, ok = cholesky_where(S.reshape(N * P, m, m))
        y = np.linalg.solve(L, nu.reshape(N * P, m, 1))[..., 0]
        logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1)
        out = np.where(ok, -0.5 * np.sum(y * y, axis=1) - 0.5 * logdet, -np.inf)
    return np.asarray(out, dtype=np.float64).reshape(N, P)


def reweigh(
    parts: Particles, loglik: Array, pf: PF, rngs: Sequence[np.random.Generator]
) -> tuple[Particles, NDArray[np.bool_]]:
    """The weights multiplied by the likelihoods (N, P) and normalised; systematic
    resampling (each run's own stream) where the effective sample size falls below the
    threshold, the landmark EKFs going with their particles. Also which runs had every
    weight zero or undefined (reset to uniform)."""
    P = parts.logw.shape[1]
    logw, recovered = _normalised(parts.logw + loglik)
    X, LM, LC = parts.X, parts.LM, parts.LC
    w = np.exp(logw)
    ess = 1.0 / np.sum(w * w, axis=1)
    if (ess < pf.threshold * P).any():
        X, LM, LC, logw = X.copy(), LM.copy(), LC.copy(), logw.copy()
        for i in np.flatnonzero(ess < pf.threshold * P).tolist():
            idx = systematic_resample(w[i], float(rngs[i].random()))
            X[i], LM[i], LC[i] = X[i][idx], LM[i][idx], LC[i][idx]
            logw[i] = -math.log(P)
    return Particles(X, logw, LM, LC), recovered


def _normalised(logw: Array) -> tuple[Array, NDArray[np.bool_]]:
    """Log-weights normalised by the log-sum-exp; a run whose every weight is zero or
    undefined gets uniform weights (and is flagged)."""
    P = logw.shape[1]
    top = np.max(np.where(np.isfinite(logw), logw, -np.inf), axis=1)
    bad = ~np.isfinite(top)
    safe = np.where(bad, 0.0, top)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        total = np.log(np.sum(np.exp(np.where(np.isfinite(logw), logw, -np.inf) - safe[:, None]),
                              axis=1))  # fmt: skip
        out = logw - (safe + total)[:, None]
    out = np.where(np.isfinite(out), out, -np.inf)
    out[bad] = -math.log(P)
    return out, bad


def summary(parts: Particles, layout: MapLayout, placed: NDArray[np.bool_]) -> tuple[Array, Array]:
    """The padded state's mean (N, n) and covariance (N, n, n) of each run's mixture:
    placed (N, L) says which slots hold a landmark (the others stay zero)."""
    N, P, r = parts.X.shape
    L = layout.slots
    w = np.exp(parts.logw)
    full = np.zeros((N, P, layout.n))
    full[:, :, :r] = parts.X
    full[:, :, r:] = np.where(placed[:, None, :, None], parts.LM[:, :, :L], 0.0).reshape(N, P, -1)
    mean, cov = moments(full, w, layout.full_angular)
    own = np.einsum("np,npjab->njab", w, parts.LC[:, :, :L])  # each landmark's EKF, averaged
    for j in range(L):
        at = layout.at(j)
        cov[:, at, at] += np.where(placed[:, j, None, None], own[:, j], 0.0)
    return mean, symmetrize(cov)

"""Rauch-Tung-Striebel smoothing on arrays (KF, EKF; the unscented RTS for the UKF).

Over the beliefs at the end of each step, k = K-1 down to 0:

    C_k   = D_{k+1} (P-_{k+1})^+            D_{k+1} = Cov(x_k, x_{k+1} | z_1..k)
    m^s_k = m_k + C_k (m^s_{k+1} (-) m-_{k+1})
    P^s_k = P_k + C_k (P^s_{k+1} - P-_{k+1}) C_k^T

with (P-)^+ the pseudo-inverse (a least-squares solve: the first priors of the
seed scenarios are singular, P_0 = 0) and (-) the model's residual (heading
wrapped). D = P_k F^T for the KF and EKF (F = df/dx at m_k); for the UKF it is the
sigma-point cross-covariance of the augmented prediction. The smoothed mean and
covariance go in smoothed.csv beside steps.csv (steps.csv stays the SPEC's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from beliefsim.angles import wrap_components
from beliefsim.errors import ModelError
from beliefsim.filters.base import Array
from beliefsim.models.base import MotionModel

SMOOTHABLE = ("kf", "ekf", "ukf")


def _cross_linear(motion, m: Array, P: Array, u: Array) -> Array:  # type: ignore[no-untyped-def]
    F = motion.F_x(m, u)
    out: Array = P @ F.T
    return out


def _cross_unscented(motion, m: Array, P: Array, u: Array, params: Mapping[str, float]) -> Array:  # type: ignore[no-untyped-def]
    """Cov(x_k, x_k+1): the UKF's own transform of the step (``filters.ukf.transform``)."""
    from beliefsim.filters.ukf import deviations, sigma_weights, spread, transform

    n = motion.n
    w = sigma_weights(n + motion.nw, params["alpha"], params["beta"], params["kappa"])
    X, Y, y_mean = transform(m[None], P[None], u, motion, w)
    dy = deviations(Y, y_mean, motion.residual)
    dx = deviations(X[..., :n], m[None], motion.residual)
    out: Array = spread(dx, w.Wc, dy)[0]
    return out


def rts(
    kind: str,
    motion: MotionModel | Sequence[MotionModel],
    params: Mapping[str, float],
    post: tuple[Array, Array],
    prior: tuple[Array, Array],
    controls: Array,
) -> tuple[Array, Array]:
    """Smoothed means (K + 1, n) and covariances (K + 1, n, n) at the end of each step.

    ``post``: the filter's belief at the end of each step k = 0..K, means (K + 1, n)
    and covariances (K + 1, n, n); ``prior``: its prediction of each step k = 1..K,
    (K, n) and (K, n, n); ``controls`` (K, p) the inputs of those predictions;
    ``kind`` the filter (kf, ekf, ukf) and ``params`` its options (the UKF's spread).
    ``motion``: the filter's motion model, or one per step k = 1..K (a data run's steps
    have their own lengths); each step is relinearised at its own filtered estimate.
    """
    if kind not in SMOOTHABLE:
        raise ModelError(
            f"--smooth: expected filter.type one of {', '.join(SMOOTHABLE)}, got {kind!r}"
        )
    K = len(post[0]) - 1
    motions: list[MotionModel] = (
        list(motion) if isinstance(motion, list | tuple) else [motion] * K  # type: ignore[list-item]
    )
    means, covs = post
    prior_means, prior_covs = prior
    ms = np.empty_like(means)
    Ps = np.empty_like(covs)
    ms[K] = means[K]
    Ps[K] = covs[K]
    for k in range(K - 1, -1, -1):
        m, P = means[k], covs[k]
        mp, Pp = prior_means[k], prior_covs[k]
        u = controls[k]
        step = motions[k]
        D = (
            _cross_unscented(step, m, P, u, params)
            if kind == "ukf"
            else _cross_linear(step, m, P, u)
        )
        C = np.linalg.lstsq(Pp, D.T, rcond=1e-12)[0].T  # D Pp^+ (Pp symmetric)
        dm = step.residual(ms[k + 1][None, :], mp[None, :])[0]
        ms[k] = wrap_components(m + C @ dm, step.angular)
        Pk = P + C @ (Ps[k + 1] - Pp) @ C.T
        Ps[k] = 0.5 * (Pk + Pk.T)
    return ms, Ps

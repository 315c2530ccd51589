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
    """Cov(x_k, x_k+1) of each run: P F^T, F = df/dx at the run's own estimate."""
    F = motion.F_x(m, u)
    out: Array = np.matmul(P, F.swapaxes(-1, -2))
    return out


def _cross_unscented(motion, m: Array, P: Array, u: Array, params: Mapping[str, float]) -> Array:  # type: ignore[no-untyped-def]
    """Cov(x_k, x_k+1) of each run: the UKF's own transform of the step
    (``filters.ukf.transform``)."""
    from beliefsim.filters.ukf import deviations, sigma_weights, spread, transform

    n = motion.n
    w = sigma_weights(n + motion.nw, params["alpha"], params["beta"], params["kappa"])
    X, Y, y_mean = transform(m, P, u, motion, w)
    dy = deviations(Y, y_mean, motion.residual)
    dx = deviations(X[..., :n], m, motion.residual)
    return spread(dx, w.Wc, dy)


def rts(
    kind: str,
    motion: MotionModel | Sequence[MotionModel],
    params: Mapping[str, float],
    post: tuple[Array, Array],
    prior: tuple[Array, Array],
    controls: Array,
) -> tuple[Array, Array]:
    """One run's smoothed means (K + 1, n) and covariances (K + 1, n, n): ``rts_stack``
    on a stack of one (the arguments of rts_stack without their first axis)."""
    ms, Ps = rts_stack(
        kind, motion, params, (post[0][None], post[1][None]), (prior[0][None], prior[1][None]),
        controls,
    )  # fmt: skip
    return ms[0], Ps[0]


def rts_stack(
    kind: str,
    motion: MotionModel | Sequence[MotionModel],
    params: Mapping[str, float],
    post: tuple[Array, Array],
    prior: tuple[Array, Array],
    controls: Array,
) -> tuple[Array, Array]:
    """Each run's smoothed means (N, K + 1, n) and covariances (N, K + 1, n, n) at the end
    of each step: the smoother written once, on a stack of runs.

    ``post``: the filter's belief at the end of each step k = 0..K, means (N, K + 1, n)
    and covariances (N, K + 1, n, n); ``prior``: its prediction of each step k = 1..K,
    (N, K, n) and (N, K, n, n); ``controls`` (K, p) the inputs of those predictions, the
    same for every run (as a batch's runs share their schedule); ``kind`` the filter
    (kf, ekf, ukf) and ``params`` its options (the UKF's spread). ``motion``: the
    filter's motion model, or one per step k = 1..K (a data run's steps have their own
    lengths); each run's step is relinearised at its own filtered estimate.
    """
    if kind not in SMOOTHABLE:
        raise ModelError(
            f"--smooth: expected filter.type one of {', '.join(SMOOTHABLE)}, got {kind!r}"
        )
    means, covs = post
    prior_means, prior_covs = prior
    N, K = means.shape[0], means.shape[1] - 1
    motions: list[MotionModel] = (
        list(motion) if isinstance(motion, list | tuple) else [motion] * K  # type: ignore[list-item]
    )
    ms = np.empty_like(means)
    Ps = np.empty_like(covs)
    ms[:, K] = means[:, K]
    Ps[:, K] = covs[:, K]
    for k in range(K - 1, -1, -1):
        m, P = means[:, k], covs[:, k]
        mp, Pp = prior_means[:, k], prior_covs[:, k]
        u = controls[k]
        step = motions[k]
        D = (
            _cross_unscented(step, m, P, u, params)
            if kind == "ukf"
            else _cross_linear(step, m, P, u)
        )
        # C = D Pp^+ (Pp symmetric): a least-squares solve per run (numpy's lstsq takes
        # one matrix; the pseudo-inverse because the seed's first priors are singular)
        C = np.stack([np.linalg.lstsq(Pp[i], D[i].T, rcond=1e-12)[0].T for i in range(N)])
        dm = step.residual(ms[:, k + 1], mp)
        ms[:, k] = wrap_components(m + np.matmul(C, dm[..., None])[..., 0], step.angular)
        Pk = P + np.matmul(np.matmul(C, Ps[:, k + 1] - Pp), C.swapaxes(-1, -2))
        Ps[:, k] = 0.5 * (Pk + Pk.swapaxes(-1, -2))
    return ms, Ps

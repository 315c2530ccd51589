"""Batched filters written the way users of other tools write them, for bench_engine.

Each takes one chunk's truth and measurements (``simulate_chunk``: x (K+1, n, N),
z (M, m, N)) and filters every run of it, with the NEES of every step, as
beliefsim's engine does; each returns the seconds of one pass after a warm-up pass
(JAX's compile stays out of the timing) and each run's mean NEES, which the
bench holds to beliefsim's (the same filter, so the same numbers).

- ``jax_vmap``: the scenario's KF (q1) or EKF (q2b) as one run's ``lax.scan``
  over time, ``jax.vmap`` over the runs, ``jax.jit``, float64: the usual way to
  batch a filter in JAX. The update every ``every`` steps is a ``lax.cond`` (a
  select under vmap, as JAX does it).
- ``simdkalman_q1``: simdkalman's KalmanFilter (vectorised across series),
  q1 with the constant control folded into the state (x, y, 1), measurements
  missing (NaN) between updates; its ``compute(filtered=True)`` gives means and
  covariances,
  from which the NEES is computed with numpy.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from beliefsim.scenarios.values import Scenario


def _best(fn: Any, reps: int = 3) -> tuple[float, np.ndarray]:
    out = np.asarray(fn())  # warm-up (compile); its result is checked by the caller
    t = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t, out


def jax_vmap(sc: Scenario, x: np.ndarray, z: np.ndarray) -> tuple[float, np.ndarray] | None:
    """(seconds per pass, each run's mean NEES over steps 1..K) of a jitted, vmapped JAX
    filter over the chunk; None without JAX."""
    try:
        import jax
        import jax.numpy as jnp
    except ImportError:
        return None
    jax.config.update("jax_enable_x64", True)
    K, every = sc.steps, sc.sensors[0].every
    s = sc.filter_sensors()[0]
    R = jnp.asarray(s.noise_cov)
    m_ = sc.filter_motion()
    n = x.shape[1]
    if sc.motion.type == "linear":
        A = jnp.asarray(m_.A)  # type: ignore[attr-defined]
        Bu = jnp.asarray(np.asarray(m_.B) @ np.asarray(sc.control))  # type: ignore[attr-defined]
        Q = jnp.asarray(m_.Q_step)  # type: ignore[attr-defined]
        C = jnp.asarray(s.C)  # type: ignore[attr-defined]

        def predict(mu: Any, P: Any) -> Any:
            return A @ mu + Bu, A @ P @ A.T + Q

        def measure(mu: Any) -> Any:
            return C @ mu, C

        def residual(nu: Any) -> Any:
            return nu

    else:
        T = sc.dt
        v, om = m_.speeds(np.asarray(sc.control))  # type: ignore[attr-defined]
        Sw = jnp.asarray(m_.noise_cov)
        L = jnp.asarray(s.landmark)  # type: ignore[attr-defined]

        def wrap(a: Any) -> Any:
            return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi

        def predict(mu: Any, P: Any) -> Any:
            c, s_ = jnp.cos(mu[2]), jnp.sin(mu[2])
            F = jnp.array([[1.0, 0.0, -T * v * s_], [0.0, 1.0, T * v * c], [0.0, 0.0, 1.0]])
            W = jnp.array([[T * c, 0.0], [T * s_, 0.0], [0.0, T]])
            mu = jnp.array([mu[0] + T * v * c, mu[1] + T * v * s_, wrap(mu[2] + T * om)])
            return mu, F @ P @ F.T + W @ Sw @ W.T

        def measure(mu: Any) -> Any:
            d = L - mu[:2]
            q = d @ d
            r = jnp.sqrt(q)
            H = jnp.array([[-d[0] / r, -d[1] / r, 0.0], [d[1] / q, -d[0] / q, -1.0]])
            return jnp.array([r, jnp.arctan2(d[1], d[0]) - mu[2]]), H

        def residual(nu: Any) -> Any:  # the angle of a difference (nu: bearing; e: heading)
            return nu.at[-1].set(wrap(nu[-1]))

    def one_run(x_run: Any, z_run: Any) -> Any:  # x_run (K+1, n), z_run (M, m)
        def step(carry: Any, k: Any) -> Any:
            mu, P, acc = carry
            mu, P = predict(mu, P)

            def update(mu: Any, P: Any) -> Any:
                zh, H = measure(mu)
                S = H @ P @ H.T + R
                Kg = jnp.linalg.solve(S, H @ P).T
                mu = mu + Kg @ residual(z_run[k // every - 1] - zh)
                IKH = jnp.eye(n) - Kg @ H
                return mu, IKH @ P @ IKH.T + Kg @ R @ Kg.T

            mu, P = jax.lax.cond(k % every == 0, update, lambda a, b: (a, b), mu, P)
            e = residual(x_run[k] - mu) if n == 3 else x_run[k] - mu
            # NEES where P is positive definite by beliefsim's rule (the L D L^T pivots,
            # ratios of leading minors, above 1e-12 of the largest diagonal entry; q2b's
            # first prior is singular), with a solve on a stand-in identity elsewhere
            minors = [jnp.linalg.det(P[: i + 1, : i + 1]) for i in range(n)]
            pivots = [minors[0]] + [minors[i] / minors[i - 1] for i in range(1, n)]
            ok = jnp.all(jnp.array(pivots) > 1e-12 * jnp.max(jnp.diag(P)))
            q = jnp.where(ok, e @ jnp.linalg.solve(jnp.where(ok, P, jnp.eye(n)), e), 0.0)
            return (mu, P, (acc[0] + q, acc[1] + ok)), None

        init = (jnp.asarray(sc.initial_state, dtype=jnp.float64), jnp.asarray(sc.initial_cov),
                (0.0, 0))  # fmt: skip
        (_, _, acc), _ = jax.lax.scan(step, init, jnp.arange(1, K + 1))
        return acc[0] / acc[1]

    run_all = jax.jit(jax.vmap(one_run))
    xj = jnp.asarray(np.ascontiguousarray(x.transpose(2, 0, 1)))
    zj = jnp.asarray(np.ascontiguousarray(z.transpose(2, 0, 1)))
    return _best(lambda: run_all(xj, zj).block_until_ready())


def jax_vmap_shared_cov(
    sc: Scenario, x: np.ndarray, z: np.ndarray
) -> tuple[float, np.ndarray] | None:
    """The like-for-like JAX baseline of beliefsim's q1 path: a linear filter's covariance
    does not depend on the data, so P, the gains and P^-1 are computed once per pass (one
    scan, not vmapped) and each run only propagates its mean and its NEES (vmapped).
    (seconds per pass, each run's mean NEES over steps 1..K); None without JAX."""
    try:
        import jax
        import jax.numpy as jnp
    except ImportError:
        return None
    jax.config.update("jax_enable_x64", True)
    if sc.motion.type != "linear":
        raise ValueError("the shared covariance holds for linear models only")
    K, every = sc.steps, sc.sensors[0].every
    s = sc.filter_sensors()[0]
    m_ = sc.filter_motion()
    n = x.shape[1]
    A = jnp.asarray(m_.A)  # type: ignore[attr-defined]
    Bu = jnp.asarray(np.asarray(m_.B) @ np.asarray(sc.control))  # type: ignore[attr-defined]
    Q = jnp.asarray(m_.Q_step)  # type: ignore[attr-defined]
    C = jnp.asarray(s.C)  # type: ignore[attr-defined]
    R = jnp.asarray(s.noise_cov)
    m = C.shape[0]

    def cov_step(P: Any, k: Any) -> Any:
        P = A @ P @ A.T + Q

        def update(P: Any) -> Any:
            S = C @ P @ C.T + R
            Kg = jnp.linalg.solve(S, C @ P).T
            IKH = jnp.eye(n) - Kg @ C
            return IKH @ P @ IKH.T + Kg @ R @ Kg.T, Kg

        P, Kg = jax.lax.cond(k % every == 0, update, lambda P: (P, jnp.zeros((n, m))), P)
        minors = [jnp.linalg.det(P[: i + 1, : i + 1]) for i in range(n)]
        pivots = [minors[0]] + [minors[i] / minors[i - 1] for i in range(1, n)]
        ok = jnp.all(jnp.array(pivots) > 1e-12 * jnp.max(jnp.diag(P)))
        Pinv = jnp.where(ok, jnp.linalg.inv(jnp.where(ok, P, jnp.eye(n))), 0.0)
        return P, (Kg, Pinv, ok)

    def one_run(x_run: Any, z_run: Any, gains: Any, pinvs: Any, oks: Any) -> Any:
        def step(carry: Any, k: Any) -> Any:
            mu, acc = carry
            mu = A @ mu + Bu
            upd = k % every == 0
            zk = z_run[jnp.maximum(k // every - 1, 0)]
            mu = jnp.where(upd, mu + gains[k - 1] @ (zk - C @ mu), mu)
            e = x_run[k] - mu
            q = e @ pinvs[k - 1] @ e
            return (mu, (acc[0] + q, acc[1] + oks[k - 1])), None

        init = (jnp.asarray(sc.initial_state, dtype=jnp.float64), (0.0, 0))
        (_, acc), _ = jax.lax.scan(step, init, jnp.arange(1, K + 1))
        return acc[0] / acc[1]

    def run_all(xj: Any, zj: Any) -> Any:
        _, (gains, pinvs, oks) = jax.lax.scan(
            cov_step, jnp.asarray(sc.initial_cov), jnp.arange(1, K + 1)
        )
        return jax.vmap(one_run, in_axes=(0, 0, None, None, None))(xj, zj, gains, pinvs, oks)

    run_jit = jax.jit(run_all)
    xj = jnp.asarray(np.ascontiguousarray(x.transpose(2, 0, 1)))
    zj = jnp.asarray(np.ascontiguousarray(z.transpose(2, 0, 1)))
    return _best(lambda: run_jit(xj, zj).block_until_ready())


def simdkalman_q1(sc: Scenario, x: np.ndarray, z: np.ndarray) -> tuple[float, np.ndarray] | None:
    """(seconds per pass, each run's mean NEES) of simdkalman's filter over a q1 chunk."""
    try:
        import simdkalman
    except ImportError:
        return None
    K, every = sc.steps, sc.sensors[0].every
    m_ = sc.filter_motion()
    s = sc.filter_sensors()[0]
    Bu = np.asarray(m_.B) @ np.asarray(sc.control)  # type: ignore[attr-defined]
    A = np.eye(3)
    A[:2, :2] = m_.A  # type: ignore[attr-defined]
    A[:2, 2] = Bu
    Q = np.zeros((3, 3))
    Q[:2, :2] = m_.Q_step  # type: ignore[attr-defined]
    C = np.zeros((2, 3))
    C[:, :2] = s.C  # type: ignore[attr-defined]
    kf = simdkalman.KalmanFilter(
        state_transition=A, process_noise=Q, observation_model=C, observation_noise=s.noise_cov
    )
    N = x.shape[2]
    data = np.full((N, K, 2), np.nan)  # step k's measurement at index k - 1
    data[:, every - 1 :: every, :] = z.transpose(2, 0, 1)
    # simdkalman's prior at index 0 is not predicted: give it step 1's prior
    A2 = np.asarray(m_.A)  # type: ignore[attr-defined]
    init = np.array([*(A2 @ np.asarray(sc.initial_state) + Bu), 1.0])
    init_cov = np.zeros((3, 3))
    init_cov[:2, :2] = A2 @ np.asarray(sc.initial_cov) @ A2.T + m_.Q_step  # type: ignore[attr-defined]
    truth = x[1:].transpose(2, 0, 1)  # (N, K, 2)

    def once() -> np.ndarray:
        r = kf.compute(
            data, 0, initial_value=init, initial_covariance=init_cov,
            smoothed=False, filtered=True, observations=False,
        ).filtered  # fmt: skip
        e = truth - r.states.mean[..., :2]
        P = r.states.cov[..., :2, :2]
        nees = np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])
        out: np.ndarray = nees.mean(axis=1)
        return out

    return _best(once, reps=2)

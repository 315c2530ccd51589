"""The per-run compiled kernel of ``engine.fast`` (one loop per run, for the layouts the
lane kernels do not take). Module-level so that numba can cache its compilation.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from beliefsim.engine._vmath import dd_prior, wrap
from beliefsim.models.sensors import LANDMARK_EPSILON


@nb.njit(cache=True, error_model="numpy")
def run_one(  # type: ignore[no-untyped-def]
    r, motion_kind, sensor_kind, n, m, K, every, dt, A, B, u, wheel, Lw, Sw, Q,
    C, landmark, Lz, R, x0, L0, P0, e0, w, ez, bsum, bcnt, bnis, bnis_cnt, runs, block, rtol,
):  # fmt: skip
    """Run r of the chunk: truth, measurements, filter and per-step statistics."""
    nw = Lw.shape[0]
    v = wheel[0]
    om = wheel[1]
    x = np.empty(n)
    mu = np.empty(n)
    P = np.empty((n, n))
    Pn = np.empty((n, n))
    for i in range(n):
        acc = x0[i]
        for j in range(n):
            acc += L0[i, j] * e0[r, j]
        x[i] = acc
        mu[i] = x0[i]
        for j in range(n):
            P[i, j] = P0[i, j]
    H = np.zeros((m, n))
    S = np.empty((m, m))
    Ls = np.zeros((m, m))
    HP = np.empty((m, n))
    Kg = np.empty((n, m))
    nu = np.empty(m)
    zz = np.empty(m)
    zh = np.empty(m)
    IKH = np.empty((n, n))
    T1 = np.empty((n, n))
    err = np.empty(n)
    Lu = np.empty((n, n))
    d = np.empty(n)
    y = np.empty(n)
    wk = np.empty(nw)
    u_idx = 0
    for k in range(K + 1):
        if k > 0:
            # ---- truth: x_k = f(x_{k-1}, u, L_w e_k)
            for i in range(nw):
                acc = 0.0
                for j in range(nw):
                    acc += Lw[i, j] * w[r, k - 1, j]
                wk[i] = acc
            if motion_kind == 1:
                vs = v + wk[0]
                th = x[2]
                x[0] = x[0] + dt * vs * math.cos(th)
                x[1] = x[1] + dt * vs * math.sin(th)
                x[2] = wrap(th + dt * (om + wk[1]))
            else:
                for i in range(n):
                    T1[0, i] = x[i]
                for i in range(n):
                    acc = 0.0
                    for j in range(n):
                        acc += A[i, j] * T1[0, j]
                    x[i] = acc + B[i, 0] * u[0] + B[i, 1] * u[1] + dt * wk[i]
            # ---- predict
            if motion_kind == 1:
                th = mu[2]
                m0, m1, m2, n00, n01, n02, n11, n12, n22 = dd_prior(
                    mu[0], mu[1], th, math.cos(th), math.sin(th),
                    P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2],
                    dt, v, om, Sw[0, 0], Sw[0, 1], Sw[1, 1],
                )  # fmt: skip
                P[0, 0], P[0, 1], P[0, 2] = n00, n01, n02
                P[1, 0], P[1, 1], P[1, 2] = n01, n11, n12
                P[2, 0], P[2, 1], P[2, 2] = n02, n12, n22
                mu[0] = m0
                mu[1] = m1
                mu[2] = wrap(m2)
            else:
                for i in range(n):
                    T1[0, i] = mu[i]
                for i in range(n):
                    acc = 0.0
                    for j in range(n):
                        acc += A[i, j] * T1[0, j]
                    mu[i] = acc + B[i, 0] * u[0] + B[i, 1] * u[1]
                for i in range(n):  # A P
                    for j in range(n):
                        acc = 0.0
                        for q in range(n):
                            acc += A[i, q] * P[q, j]
                        T1[i, j] = acc
                for i in range(n):  # (A P) A^T + Q, upper then mirrored
                    for j in range(i, n):
                        acc = 0.0
                        for q in range(n):
                            acc += T1[i, q] * A[j, q]
                        Pn[i, j] = acc + Q[i, j]
                        Pn[j, i] = Pn[i, j]
                for i in range(n):
                    for j in range(n):
                        P[i, j] = Pn[i, j]
            # ---- update
            if k % every == 0:
                # the measurement of the truth
                if sensor_kind == 1:
                    ddx = landmark[0] - x[0]
                    ddy = landmark[1] - x[1]
                    zz[0] = math.hypot(ddx, ddy)
                    zz[1] = math.atan2(ddy, ddx) - x[2]
                    zz[1] = wrap(zz[1])
                else:
                    for i in range(m):
                        acc = 0.0
                        for j in range(n):
                            acc += C[i, j] * x[j]
                        zz[i] = acc
                for i in range(m):
                    acc = 0.0
                    for j in range(m):
                        acc += Lz[i, j] * ez[r, u_idx, j]
                    zz[i] += acc
                if sensor_kind == 1:
                    zz[1] = wrap(zz[1])
                ok = True
                if sensor_kind == 1:
                    ddx = landmark[0] - mu[0]
                    ddy = landmark[1] - mu[1]
                    qq = ddx * ddx + ddy * ddy
                    rho = math.sqrt(qq)
                    if math.hypot(ddx, ddy) < LANDMARK_EPSILON:
                        ok = False
                    else:
                        zh[0] = math.hypot(ddx, ddy)
                        zh[1] = wrap(math.atan2(ddy, ddx) - mu[2])
                        H[0, 0] = -ddx / rho
                        H[0, 1] = -ddy / rho
                        H[0, 2] = 0.0
                        H[1, 0] = ddy / qq
                        H[1, 1] = -ddx / qq
                        H[1, 2] = -1.0
                else:
                    for i in range(m):
                        acc = 0.0
                        for j in range(n):
                            H[i, j] = C[i, j]
                            acc += C[i, j] * mu[j]
                        zh[i] = acc
                nis = math.nan
                if ok:
                    for i in range(m):
                        nu[i] = zz[i] - zh[i]
                    if sensor_kind == 1:
                        nu[1] = wrap(nu[1])
                    for i in range(m):  # H P
                        for j in range(n):
                            acc = 0.0
                            for q in range(n):
                                acc += H[i, q] * P[q, j]
                            HP[i, j] = acc
                    for i in range(m):  # S = H P H^T + R
                        for j in range(i, m):
                            acc = 0.0
                            for q in range(n):
                                acc += HP[i, q] * H[j, q]
                            S[i, j] = acc + R[i, j]
                            S[j, i] = S[i, j]
                    for j in range(m):  # Cholesky
                        dd = S[j, j]
                        for q in range(j):
                            dd -= Ls[j, q] * Ls[j, q]
                        if not dd > 0.0:
                            ok = False
                            break
                        Ls[j, j] = math.sqrt(dd)
                        for i in range(j + 1, m):
                            acc = S[i, j]
                            for q in range(j):
                                acc -= Ls[i, q] * Ls[j, q]
                            Ls[i, j] = acc / Ls[j, j]
                if ok:
                    for c_ in range(n):  # K^T column c_: S k = (H P)[:, c_]
                        for i in range(m):
                            acc = HP[i, c_]
                            for q in range(i):
                                acc -= Ls[i, q] * zh[q]
                            zh[i] = acc / Ls[i, i]
                        for i in range(m - 1, -1, -1):
                            acc = zh[i]
                            for q in range(i + 1, m):
                                acc -= Ls[q, i] * Kg[c_, q]
                            Kg[c_, i] = acc / Ls[i, i]
                    nis = 0.0
                    for i in range(m):  # ||L^-1 nu||^2
                        acc = nu[i]
                        for q in range(i):
                            acc -= Ls[i, q] * zz[q]
                        zz[i] = acc / Ls[i, i]
                        nis += zz[i] * zz[i]
                    for i in range(n):
                        acc = 0.0
                        for j in range(m):
                            acc += Kg[i, j] * nu[j]
                        mu[i] += acc
                    if motion_kind == 1:
                        mu[2] = wrap(mu[2])
                    for i in range(n):  # I - K H
                        for j in range(n):
                            acc = 1.0 if i == j else 0.0
                            for q in range(m):
                                acc -= Kg[i, q] * H[q, j]
                            IKH[i, j] = acc
                    for i in range(n):  # (I - K H) P
                        for j in range(n):
                            acc = 0.0
                            for q in range(n):
                                acc += IKH[i, q] * P[q, j]
                            T1[i, j] = acc
                    for i in range(n):  # ... (I - K H)^T + K R K^T
                        for j in range(i, n):
                            acc = 0.0
                            for q in range(n):
                                acc += T1[i, q] * IKH[j, q]
                            kr = 0.0
                            for a_ in range(m):
                                t = 0.0
                                for b_ in range(m):
                                    t += Kg[i, b_] * R[b_, a_]
                                kr += t * Kg[j, a_]
                            Pn[i, j] = acc + kr
                            Pn[j, i] = Pn[i, j]
                    for i in range(n):
                        for j in range(n):
                            P[i, j] = Pn[i, j]
                if nis == nis:
                    b_ = r // block
                    bnis[b_, u_idx] += nis
                    bnis_cnt[b_, u_idx] += 1
                    runs[2, r] += nis
                    runs[3, r] += 1.0
                u_idx += 1
        # ---- statistics at the end of step k
        for i in range(n):
            err[i] = x[i] - mu[i]
        if motion_kind == 1:
            err[2] = wrap(err[2])
        scale = P[0, 0]
        for i in range(1, n):
            if P[i, i] > scale:
                scale = P[i, i]
        floor = max(scale, 2.2250738585072014e-308) * rtol
        good = True
        for j in range(n):
            dj = P[j, j]
            for q in range(j):
                dj -= Lu[j, q] * Lu[j, q] * d[q]
            if not dj > floor:
                good = False
                break
            d[j] = dj
            for i in range(j + 1, n):
                acc = P[i, j]
                for q in range(j):
                    acc -= Lu[i, q] * Lu[j, q] * d[q]
                Lu[i, j] = acc / dj
        if good:
            qv = 0.0
            for i in range(n):
                acc = err[i]
                for q in range(i):
                    acc -= Lu[i, q] * y[q]
                y[i] = acc
                qv += y[i] * y[i] / d[i]
            b_ = r // block
            bsum[b_, 0, k] += qv
            bcnt[b_, k] += 1
            if k > 0:
                runs[0, r] += qv
                runs[1, r] += 1.0
        b_ = r // block
        sp = err[0] * err[0] + err[1] * err[1]
        sh = err[2] * err[2] if n > 2 else 0.0
        bsum[b_, 1, k] += sp
        bsum[b_, 2, k] += sh
        if k > 0:
            runs[4, r] += sp
            runs[5, r] += sh


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel(  # type: ignore[no-untyped-def]
    motion_kind, sensor_kind, n, m, K, every, dt, A, B, u, wheel, Lw, Sw, Q,
    C, landmark, Lz, R, x0, L0, P0, e0, w, ez, bsum, bcnt, bnis, bnis_cnt, runs, block, rtol,
):  # fmt: skip
    """Every run of the chunk: blocks of runs in parallel, the runs of a block in order
    (so every block sum is added in run order: deterministic, whatever the threads)."""
    N = e0.shape[0]
    for blk in nb.prange((N + block - 1) // block):
        for r in range(blk * block, min(N, (blk + 1) * block)):
            run_one(
            r, motion_kind, sensor_kind, n, m, K, every, dt, A, B, u, wheel, Lw, Sw, Q,
                C, landmark, Lz, R, x0, L0, P0, e0, w, ez, bsum, bcnt, bnis, bnis_cnt, runs, block,
                rtol,
            )  # fmt: skip

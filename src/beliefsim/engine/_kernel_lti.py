"""The compiled kernels of linear time-invariant scenarios (q1): the covariance, gains and
P^-1 computed once for every run; runs as vector lanes.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from beliefsim.engine._noise import noise_start, noise_step, noise_update
from beliefsim.engine._vmath import sum8


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel_lti_lanes(K, model, src, acc):  # type: ignore[no-untyped-def]
    """A linear time-invariant model of any n, m (``_structs.LTI``) over K steps, its
    runs' normals drawn beforehand (``src``: e0 (n, N), w (K, nw, N), z (U, m, N)),
    sums into ``acc``: every inner loop runs over the runs of a block (vector lanes,
    which the compiler vectorises); block sums are added in run order."""
    every, dt, A, Bu, Lw, C, Lz = (
        model.every,
        model.dt,
        model.A,
        model.Bu,
        model.Lw,
        model.C,
        model.Lz,
    )
    x0, L0, Kg, Sinv, Pinv, nees_ok = (
        model.x0,
        model.L0,
        model.Kg,
        model.Sinv,
        model.Pinv,
        model.nees_ok,
    )
    e0, w, ez = src.e0, src.w, src.z
    bsum, bcnt, bnis, bnis_cnt, runs = acc.bsum, acc.bcnt, acc.bnis, acc.bnis_cnt, acc.runs
    block = acc.block
    N = e0.shape[1]
    n = A.shape[0]
    m = C.shape[0]
    nw = Lw.shape[0]
    for blk in nb.prange((N + block - 1) // block):
        r0 = blk * block
        B = min(N, r0 + block) - r0
        X = np.empty((n, B))
        T = np.empty((n, B))
        MU = np.empty((n, B))
        E = np.empty((n, B))
        NU = np.empty((m, B))
        Q = np.empty(B)
        for i in range(n):
            for b in range(B):
                X[i, b] = x0[i]
                MU[i, b] = x0[i]
            for j in range(n):
                c = L0[i, j]
                if c != 0.0:
                    for b in range(B):
                        X[i, b] += c * e0[j, r0 + b]
        u_idx = 0
        for k in range(K + 1):
            if k > 0:
                for i in range(n):
                    for b in range(B):
                        T[i, b] = X[i, b]
                for i in range(n):
                    for b in range(B):
                        X[i, b] = 0.0
                    for j in range(n):
                        a = A[i, j]
                        for b in range(B):
                            X[i, b] += a * T[j, b]
                    for j in range(nw):
                        c = dt * Lw[i, j]
                        for b in range(B):
                            X[i, b] += c * w[k - 1, j, r0 + b]
                    for b in range(B):
                        X[i, b] += Bu[k - 1, i]
                for i in range(n):
                    for b in range(B):
                        T[i, b] = MU[i, b]
                for i in range(n):
                    for b in range(B):
                        MU[i, b] = Bu[k - 1, i]
                    for j in range(n):
                        a = A[i, j]
                        for b in range(B):
                            MU[i, b] += a * T[j, b]
                if k % every == 0:
                    for i in range(m):
                        for b in range(B):
                            NU[i, b] = 0.0
                        for j in range(n):
                            c = C[i, j]
                            for b in range(B):
                                NU[i, b] += c * (X[j, b] - MU[j, b])
                        for j in range(m):
                            c = Lz[i, j]
                            for b in range(B):
                                NU[i, b] += c * ez[u_idx, j, r0 + b]
                    for b in range(B):
                        Q[b] = 0.0
                    for i in range(m):
                        for j in range(m):
                            c = Sinv[u_idx, i, j]
                            for b in range(B):
                                Q[b] += NU[i, b] * c * NU[j, b]
                    s = 0.0
                    for b in range(B):
                        s += Q[b]
                        runs[2, r0 + b] += Q[b]
                        runs[3, r0 + b] += 1.0
                    bnis[blk, u_idx] += s
                    bnis_cnt[blk, u_idx] += B
                    for i in range(n):
                        for j in range(m):
                            c = Kg[u_idx, i, j]
                            for b in range(B):
                                MU[i, b] += c * NU[j, b]
                    u_idx += 1
            for i in range(n):
                for b in range(B):
                    E[i, b] = X[i, b] - MU[i, b]
            if nees_ok[k]:
                for b in range(B):
                    Q[b] = 0.0
                for i in range(n):
                    for j in range(n):
                        c = Pinv[k, i, j]
                        for b in range(B):
                            Q[b] += E[i, b] * c * E[j, b]
                s = 0.0
                for b in range(B):
                    s += Q[b]
                bsum[blk, 0, k] += s
                bcnt[blk, k] += B
                if k > 0:
                    for b in range(B):
                        runs[0, r0 + b] += Q[b]
                        runs[1, r0 + b] += 1.0
            s = 0.0
            for b in range(B):
                q = E[0, b] * E[0, b] + E[1, b] * E[1, b]
                s += q
                if k > 0:
                    runs[4, r0 + b] += q
            bsum[blk, 1, k] += s


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel_lti2_lanes(N, K, model, src, acc):  # type: ignore[no-untyped-def]
    """kernel_lti_lanes written out for n = m = nw = 2 (q1), its noise drawn beforehand or
    by the lanes (``src``, ``_structs.Noise``): one pass over the lanes of
    a block per step, the state of a lane in registers, the constant matrices in
    scalars; the per-step block sums by sum8. NEES/NIS counts are the same for every
    run of an LTI model (the covariance is), so they are added once per block."""
    every, dt, A, Bu, Lw, C, Lz = (
        model.every,
        model.dt,
        model.A,
        model.Bu,
        model.Lw,
        model.C,
        model.Lz,
    )
    x0, L0, Kg, Sinv, Pinv, nees_ok = (
        model.x0,
        model.L0,
        model.Kg,
        model.Sinv,
        model.Pinv,
        model.nees_ok,
    )
    bsum, bcnt, bnis, bnis_cnt, runs = acc.bsum, acc.bcnt, acc.bnis, acc.bnis_cnt, acc.runs
    block = acc.block
    a00, a01, a10, a11 = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    c00, c01, c10, c11 = dt * Lw[0, 0], dt * Lw[0, 1], dt * Lw[1, 0], dt * Lw[1, 1]
    h00, h01, h10, h11 = C[0, 0], C[0, 1], C[1, 0], C[1, 1]
    z00, z01, z10, z11 = Lz[0, 0], Lz[0, 1], Lz[1, 0], Lz[1, 1]
    n_ok = 0
    for k in range(1, K + 1):
        if nees_ok[k]:
            n_ok += 1
    U = Kg.shape[0]
    for blk in nb.prange((N + block - 1) // block):
        r0 = blk * block
        B = min(N, r0 + block) - r0
        X0 = np.empty(B)
        X1 = np.empty(B)
        M0 = np.empty(B)
        M1 = np.empty(B)
        Q = np.empty(B)
        SP = np.empty(B)
        RN = np.zeros(B)  # this block's per-run sums: NEES, NIS, squared position error
        RI = np.zeros(B)
        RP = np.zeros(B)
        E0, W, Z, STW, STZ = noise_start(src, r0, B, 2, 2, 2)
        for b in range(B):
            X0[b] = x0[0] + L0[0, 0] * E0[0, b] + L0[0, 1] * E0[1, b]
            X1[b] = x0[1] + L0[1, 0] * E0[0, b] + L0[1, 1] * E0[1, b]
            M0[b] = x0[0]
            M1[b] = x0[1]
        u_idx = 0
        for k in range(K + 1):
            upd = k > 0 and k % every == 0
            u0 = Bu[max(k, 1) - 1, 0]  # B u of this step's inputs (a schedule's, or held)
            u1 = Bu[max(k, 1) - 1, 1]
            if k > 0:
                Wa, tw, cw = noise_step(src, k, r0, B, W, STW)
            else:
                Wa, tw, cw = W, 0, 0
            Za, tz, cz = Z, 0, 0
            if upd:
                Za, tz, cz = noise_update(src, u_idx, r0, B, Z, STZ)
                g00, g01 = Kg[u_idx, 0, 0], Kg[u_idx, 0, 1]
                g10, g11 = Kg[u_idx, 1, 0], Kg[u_idx, 1, 1]
                s00, s01 = Sinv[u_idx, 0, 0], Sinv[u_idx, 0, 1]
                s10, s11 = Sinv[u_idx, 1, 0], Sinv[u_idx, 1, 1]
                for b in range(B):
                    n0 = Za[tz, 0, cz + b]
                    n1 = Za[tz, 1, cz + b]
                    t0 = X0[b]
                    t1 = X1[b]
                    e_0 = Wa[tw, 0, cw + b]
                    e_1 = Wa[tw, 1, cw + b]
                    x_0 = a00 * t0 + a01 * t1 + c00 * e_0 + c01 * e_1 + u0
                    x_1 = a10 * t0 + a11 * t1 + c10 * e_0 + c11 * e_1 + u1
                    t0 = M0[b]
                    t1 = M1[b]
                    m_0 = u0 + a00 * t0 + a01 * t1
                    m_1 = u1 + a10 * t0 + a11 * t1
                    d0 = x_0 - m_0
                    d1 = x_1 - m_1
                    nu0 = h00 * d0 + h01 * d1 + z00 * n0 + z01 * n1
                    nu1 = h10 * d0 + h11 * d1 + z10 * n0 + z11 * n1
                    nis = nu0 * s00 * nu0 + nu0 * s01 * nu1 + nu1 * s10 * nu0 + nu1 * s11 * nu1
                    Q[b] = nis
                    RI[b] += nis
                    X0[b] = x_0
                    X1[b] = x_1
                    M0[b] = m_0 + g00 * nu0 + g01 * nu1
                    M1[b] = m_1 + g10 * nu0 + g11 * nu1
                bnis[blk, u_idx] += sum8(Q, B)
                bnis_cnt[blk, u_idx] += B
                u_idx += 1
            elif k > 0:
                for b in range(B):
                    t0 = X0[b]
                    t1 = X1[b]
                    e_0 = Wa[tw, 0, cw + b]
                    e_1 = Wa[tw, 1, cw + b]
                    X0[b] = a00 * t0 + a01 * t1 + c00 * e_0 + c01 * e_1 + u0
                    X1[b] = a10 * t0 + a11 * t1 + c10 * e_0 + c11 * e_1 + u1
                    t0 = M0[b]
                    t1 = M1[b]
                    M0[b] = u0 + a00 * t0 + a01 * t1
                    M1[b] = u1 + a10 * t0 + a11 * t1
            if nees_ok[k]:
                p00, p01 = Pinv[k, 0, 0], Pinv[k, 0, 1]
                p10, p11 = Pinv[k, 1, 0], Pinv[k, 1, 1]
                for b in range(B):
                    d0 = X0[b] - M0[b]
                    d1 = X1[b] - M1[b]
                    q = d0 * p00 * d0 + d0 * p01 * d1 + d1 * p10 * d0 + d1 * p11 * d1
                    sp = d0 * d0 + d1 * d1
                    Q[b] = q
                    SP[b] = sp
                    if k > 0:
                        RN[b] += q
                        RP[b] += sp
                bsum[blk, 0, k] += sum8(Q, B)
                bcnt[blk, k] += B
            else:
                for b in range(B):
                    d0 = X0[b] - M0[b]
                    d1 = X1[b] - M1[b]
                    sp = d0 * d0 + d1 * d1
                    SP[b] = sp
                    if k > 0:
                        RP[b] += sp
            bsum[blk, 1, k] += sum8(SP, B)
        for b in range(B):
            runs[0, r0 + b] += RN[b]
            runs[1, r0 + b] += n_ok
            runs[2, r0 + b] += RI[b]
            runs[3, r0 + b] += U
            runs[4, r0 + b] += RP[b]

"""The compiled kernel of the differential drive with a range/bearing or linear sensor
(q2a, q2b): the whole EKF step, update included, as straight-line lane arithmetic.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from beliefsim.engine._noise import noise_start, noise_step, noise_update
from beliefsim.engine._vmath import (
    dd_prior,
    kalman_update_3x2,
    ldl3,
    range_bearing,
    sincos,
    sum8,
    wrap_near,
    wrap_v,
)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _update_lane(  # type: ignore[no-untyped-def]
    M, P, Q, G, RUN, b, ok, nu0, nu1, h00, h01, h02, h10, h11, h12, r00, r01, r10, r11
):  # fmt: skip
    """The EKF update of lane b (n = 3, m = 2): ``kalman_update_3x2`` on the lane's
    belief; a lane with ok false (or S not positive) keeps its prior."""
    m0, m1, m2, q00, q01, q02, q11, q12, q22, nis, ok = kalman_update_3x2(
        M[0, b], M[1, b], M[2, b], P[0, b], P[1, b], P[2, b], P[3, b], P[4, b], P[5, b],
        nu0, nu1, h00, h01, h02, h10, h11, h12, r00, r01, r10, r11, ok,
    )  # fmt: skip
    M[0, b] = m0
    M[1, b] = m1
    M[2, b] = m2
    P[0, b] = q00
    P[1, b] = q01
    P[2, b] = q02
    P[3, b] = q11
    P[4, b] = q12
    P[5, b] = q22
    g = 1.0 if ok else 0.0
    Q[b] = nis if ok else 0.0
    G[b] = g
    RUN[2, b] += nis if ok else 0.0
    RUN[3, b] += g


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel_dd_lanes(N, K, model, src, acc):  # type: ignore[no-untyped-def]
    """Differential drive + one 2-component sensor (``_structs.DiffDrive2``), N runs of
    K steps, noise from ``src`` (``_structs.Noise``), sums into ``acc``
    (``_structs.Sums``); the runs of a block are lanes: truth, predict, update (a lane
    whose update is skipped, at the landmark or with S not positive, keeps its prior by
    selects) and NEES are loops the compiler vectorises; the per-step block sums by
    sum8."""
    ranged, every, dt = model.range_bearing, model.every, model.dt
    wheel, Lw, Sw, C, landmark = model.wheel, model.Lw, model.Sw, model.C, model.landmark
    Lz, R, x0, L0, P0, rtol = model.Lz, model.R, model.x0, model.L0, model.P0, model.rtol
    bsum, bcnt, bnis, bnis_cnt, runs = acc.bsum, acc.bcnt, acc.bnis, acc.bnis_cnt, acc.runs
    block = acc.block
    sv = Sw[0, 0]
    svw = Sw[0, 1]
    sw = Sw[1, 1]
    lx = landmark[0]
    ly = landmark[1]
    r00, r01, r10, r11 = R[0, 0], R[0, 1], R[1, 0], R[1, 1]
    z00, z01, z10, z11 = Lz[0, 0], Lz[0, 1], Lz[1, 0], Lz[1, 1]
    c00, c01, c02 = C[0, 0], C[0, 1], C[0, 2]
    c10, c11, c12 = C[1, 0], C[1, 1], C[1, 2]
    for blk in nb.prange((N + block - 1) // block):
        r0 = blk * block
        B = min(N, r0 + block) - r0
        X = np.empty((3, B))
        M = np.empty((3, B))
        P = np.empty((6, B))  # p00 p01 p02 p11 p12 p22
        CS = np.empty((4, B))  # cos, sin of the truth's and the filter's heading
        Q = np.empty(B)
        G = np.empty(B)  # 1.0 where this step's NEES / NIS is defined
        SP = np.empty(B)
        SH = np.empty(B)
        RUN = np.zeros((6, B))  # this block's per-run sums, in the layout of runs
        E0, W, Z, STW, STZ = noise_start(src, r0, B, 3, 2, 2)
        for b in range(B):
            for i in range(3):
                acc = x0[i]
                for j in range(3):
                    acc += L0[i, j] * E0[j, b]
                X[i, b] = acc
                M[i, b] = x0[i]
            P[0, b] = P0[0, 0]
            P[1, b] = P0[0, 1]
            P[2, b] = P0[0, 2]
            P[3, b] = P0[1, 1]
            P[4, b] = P0[1, 2]
            P[5, b] = P0[2, 2]
        u_idx = 0
        for k in range(K + 1):
            if k > 0:
                v = wheel[k - 1, 0]  # this step's speeds (a schedule's, or the held ones)
                om = wheel[k - 1, 1]
                Wa, tw, cw = noise_step(src, k, r0, B, W, STW)
                for b in range(B):  # sin/cos of both headings, vectorised
                    s1, c1 = sincos(X[2, b])
                    s2, c2 = sincos(M[2, b])
                    CS[0, b] = c1
                    CS[1, b] = s1
                    CS[2, b] = c2
                    CS[3, b] = s2
                for b in range(B):  # vector: truth and predict arithmetic
                    e_0 = Wa[tw, 0, cw + b]
                    e_1 = Wa[tw, 1, cw + b]
                    wv = Lw[0, 0] * e_0 + Lw[0, 1] * e_1
                    wo = Lw[1, 0] * e_0 + Lw[1, 1] * e_1
                    vs = v + wv
                    X[0, b] = X[0, b] + dt * vs * CS[0, b]
                    X[1, b] = X[1, b] + dt * vs * CS[1, b]
                    X[2, b] = wrap_near(X[2, b] + dt * (om + wo))
                    m0, m1, m2, n00, n01, n02, n11, n12, n22 = dd_prior(
                        M[0, b], M[1, b], M[2, b], CS[2, b], CS[3, b],
                        P[0, b], P[1, b], P[2, b], P[3, b], P[4, b], P[5, b],
                        dt, v, om, sv, svw, sw,
                    )  # fmt: skip
                    P[0, b] = n00
                    P[1, b] = n01
                    P[2, b] = n02
                    P[3, b] = n11
                    P[4, b] = n12
                    P[5, b] = n22
                    M[0, b] = m0
                    M[1, b] = m1
                    M[2, b] = wrap_near(m2)
                if k % every == 0:
                    Za, tz, cz = noise_update(src, u_idx, r0, B, Z, STZ)
                    if ranged:
                        for b in range(B):  # vector: the update of every lane
                            n0 = Za[tz, 0, cz + b]
                            n1 = Za[tz, 1, cz + b]
                            h0, h1, _, _, _, _, _, _, _ = range_bearing(
                                lx, ly, X[0, b], X[1, b], X[2, b])  # fmt: skip
                            z0 = h0 + (z00 * n0 + z01 * n1)
                            z1 = wrap_v(h1 + (z10 * n0 + z11 * n1))
                            g0, g1, a00, a01, a02, a10, a11, a12, sing = range_bearing(
                                lx, ly, M[0, b], M[1, b], M[2, b])  # fmt: skip
                            _update_lane(M, P, Q, G, RUN, b, not sing, z0 - g0,
                                         wrap_v(z1 - g1), a00, a01, a02, a10, a11, a12,
                                         r00, r01, r10, r11)  # fmt: skip
                    else:
                        for b in range(B):
                            n0 = Za[tz, 0, cz + b]
                            n1 = Za[tz, 1, cz + b]
                            x_0 = X[0, b]
                            x_1 = X[1, b]
                            x_2 = X[2, b]
                            m0 = M[0, b]
                            m1 = M[1, b]
                            m2 = M[2, b]
                            z0 = c00 * x_0 + c01 * x_1 + c02 * x_2 + (z00 * n0 + z01 * n1)
                            z1 = c10 * x_0 + c11 * x_1 + c12 * x_2 + (z10 * n0 + z11 * n1)
                            nu0 = z0 - (c00 * m0 + c01 * m1 + c02 * m2)
                            nu1 = z1 - (c10 * m0 + c11 * m1 + c12 * m2)
                            _update_lane(M, P, Q, G, RUN, b, True, nu0, nu1, c00, c01, c02,
                                         c10, c11, c12, r00, r01, r10, r11)  # fmt: skip
                    bnis[blk, u_idx] += sum8(Q, B)
                    bnis_cnt[blk, u_idx] += int(sum8(G, B))
                    u_idx += 1
            for b in range(B):  # NEES and squared errors
                e_0 = X[0, b] - M[0, b]
                e_1 = X[1, b] - M[1, b]
                e_2 = wrap_near(X[2, b] - M[2, b])
                qv, ok = ldl3(P[0, b], P[1, b], P[2, b], P[3, b], P[4, b], P[5, b],
                               e_0, e_1, e_2, rtol)  # fmt: skip
                Q[b] = qv if ok else 0.0
                G[b] = 1.0 if ok else 0.0
                SP[b] = e_0 * e_0 + e_1 * e_1
                SH[b] = e_2 * e_2
            bsum[blk, 1, k] += sum8(SP, B)
            bsum[blk, 2, k] += sum8(SH, B)
            bsum[blk, 0, k] += sum8(Q, B)
            bcnt[blk, k] += int(sum8(G, B))
            if k > 0:
                for b in range(B):
                    RUN[0, b] += Q[b]
                    RUN[1, b] += G[b]
                    RUN[4, b] += SP[b]
                    RUN[5, b] += SH[b]
        for i in range(6):
            for b in range(B):
                runs[i, r0 + b] += RUN[i, b]

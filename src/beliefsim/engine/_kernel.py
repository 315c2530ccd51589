"""The numba kernel of ``engine.fast`` (imported only when numba is installed).

Module-level so that numba can cache its compilation on disk.
"""

from __future__ import annotations

import math

import llvmlite.binding as _llvm
import numba as nb
import numpy as np

from beliefsim.engine._rng import lanes_fill, lanes_seed
from beliefsim.models.sensors import LANDMARK_EPSILON

# LLVM's loop vectoriser gives up on a loop that needs more than 128 run-time alias
# checks, and each row of a 2-D array counts as a pointer of its own: the update loop
# of kernel_dd_lanes (a dozen rows of five arrays) would stay scalar. The limit is a
# process-wide LLVM option; it only lets loops that are already legal be vectorised
# behind more checks. Set once, when this module (the kernels' only home) is imported.
_llvm.set_option("beliefsim", "-vectorize-memory-check-threshold=1024")


@nb.njit(cache=True, inline="always", error_model="numpy")
def wrap(a: float) -> float:
    if -math.pi <= a < math.pi:
        return a
    two_pi = 2.0 * math.pi
    out: float = np.fmod(a + math.pi, two_pi)  # numba has no math.fmod; both are C fmod
    if out < 0.0:
        out += two_pi
    out -= math.pi
    if out >= math.pi:
        out -= two_pi
    return out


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
                c = math.cos(th)
                s = math.sin(th)
                a = -dt * v * s
                b = dt * v * c
                p00, p01, p02 = P[0, 0], P[0, 1], P[0, 2]
                p11, p12, p22 = P[1, 1], P[1, 2], P[2, 2]
                T2 = dt * dt
                n02 = p02 + a * p22 + T2 * c * Sw[0, 1]
                n12 = p12 + b * p22 + T2 * s * Sw[0, 1]
                n22 = p22 + T2 * Sw[1, 1]
                n00 = p00 + 2.0 * a * p02 + a * a * p22 + T2 * c * c * Sw[0, 0]
                n01 = p01 + a * p12 + b * (p02 + a * p22) + T2 * c * s * Sw[0, 0]
                n11 = p11 + 2.0 * b * p12 + b * b * p22 + T2 * s * s * Sw[0, 0]
                P[0, 0], P[0, 1], P[0, 2] = n00, n01, n02
                P[1, 0], P[1, 1], P[1, 2] = n01, n11, n12
                P[2, 0], P[2, 1], P[2, 2] = n02, n12, n22
                mu[0] = mu[0] + dt * v * c
                mu[1] = mu[1] + dt * v * s
                mu[2] = wrap(th + dt * om)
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


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel_lti(  # type: ignore[no-untyped-def]
    K, every, dt, A, Bu, Lw, C, Lz, x0, L0, e0, w, ez, Kg, Sinv, Pinv, nees_ok,
    bsum, bcnt, bnis, bnis_cnt, runs, block,
):  # fmt: skip
    """Linear time-invariant runs (q1): the covariance, gains and inverses are the same in
    every run and come precomputed; per run and step only the means move."""
    N = e0.shape[0]
    n = A.shape[0]
    m = C.shape[0]
    for blk in nb.prange((N + block - 1) // block):
        for r in range(blk * block, min(N, (blk + 1) * block)):
            x = np.empty(n)
            mu = np.empty(n)
            t = np.empty(n)
            nu = np.empty(m)
            for i in range(n):
                acc = x0[i]
                for j in range(n):
                    acc += L0[i, j] * e0[r, j]
                x[i] = acc
                mu[i] = x0[i]
            u_idx = 0
            for k in range(K + 1):
                if k > 0:
                    for i in range(n):
                        t[i] = x[i]
                    for i in range(n):
                        acc = 0.0
                        for j in range(n):
                            acc += A[i, j] * t[j]
                        wi = 0.0
                        for j in range(n):
                            wi += Lw[i, j] * w[r, k - 1, j]
                        x[i] = acc + Bu[i] + dt * wi
                    for i in range(n):
                        t[i] = mu[i]
                    for i in range(n):
                        acc = 0.0
                        for j in range(n):
                            acc += A[i, j] * t[j]
                        mu[i] = acc + Bu[i]
                    if k % every == 0:
                        for i in range(m):
                            acc = 0.0
                            for j in range(n):
                                acc += C[i, j] * (x[j] - mu[j])
                            zn = 0.0
                            for j in range(m):
                                zn += Lz[i, j] * ez[r, u_idx, j]
                            nu[i] = acc + zn
                        q = 0.0
                        for i in range(m):
                            for j in range(m):
                                q += nu[i] * Sinv[u_idx, i, j] * nu[j]
                        bnis[blk, u_idx] += q
                        bnis_cnt[blk, u_idx] += 1
                        runs[2, r] += q
                        runs[3, r] += 1.0
                        for i in range(n):
                            acc = 0.0
                            for j in range(m):
                                acc += Kg[u_idx, i, j] * nu[j]
                            mu[i] += acc
                        u_idx += 1
                e0_ = x[0] - mu[0]
                e1_ = x[1] - mu[1]
                if nees_ok[k]:
                    q = 0.0
                    for i in range(n):
                        di = x[i] - mu[i]
                        for j in range(n):
                            q += di * Pinv[k, i, j] * (x[j] - mu[j])
                    bsum[blk, 0, k] += q
                    bcnt[blk, k] += 1
                    if k > 0:
                        runs[0, r] += q
                        runs[1, r] += 1.0
                sp = e0_ * e0_ + e1_ * e1_
                bsum[blk, 1, k] += sp
                if k > 0:
                    runs[4, r] += sp


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel_lti_lanes(  # type: ignore[no-untyped-def]
    K, every, dt, A, Bu, Lw, C, Lz, x0, L0, e0, w, ez, Kg, Sinv, Pinv, nees_ok,
    bsum, bcnt, bnis, bnis_cnt, runs, block,
):  # fmt: skip
    """kernel_lti with the runs of a block as vector lanes (time-major draws:
    e0 (n, N), w (K, nw, N), ez (U, m, N)): every inner loop runs over the runs of a
    block, which the compiler vectorises; block sums are added in run order."""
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
                        X[i, b] += Bu[i]
                for i in range(n):
                    for b in range(B):
                        T[i, b] = MU[i, b]
                for i in range(n):
                    for b in range(B):
                        MU[i, b] = Bu[i]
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


# sin and cos on |x| <= 2 pi in straight-line arithmetic the compiler can vectorise
# (numba here has no vector libm): Cody-Waite reduction by pi/2 (fdlibm's split),
# Taylor polynomials to degree 17 / 16 on [-pi/4, pi/4] (truncation < 5e-17), the
# quadrant chosen by arithmetic selects. Measured against libm (a test holds it): within
# 1.2e-16 absolute (half an ulp of 1) on |x| <= 2 pi, and within 2 ulp of the result
# except within 1e-4 of the non-zero zeros (sin at +-pi, +-2 pi; cos at +-pi/2, +-3 pi/2),
# where the two-constant reduction leaves the tiny result many ulps off (at x = pi:
# 1.1e-16 for libm's 1.2e-16, some 286,000 ulp).
_TWO_OVER_PI = 0.6366197723675814
_PIO2_1 = 1.57079632673412561417e00
_PIO2_1T = 6.07710050650619224932e-11


@nb.njit(cache=True, inline="always", error_model="numpy")
def sincos(x):  # type: ignore[no-untyped-def]
    kf = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - kf * _PIO2_1) - kf * _PIO2_1T
    r2 = r * r
    sp = r * (
        1.0
        + r2
        * (
            -1.0 / 6.0
            + r2
            * (
                1.0 / 120.0
                + r2
                * (
                    -1.0 / 5040.0
                    + r2
                    * (
                        1.0 / 362880.0
                        + r2
                        * (
                            -1.0 / 39916800.0
                            + r2
                            * (
                                1.0 / 6227020800.0
                                + r2 * (-1.0 / 1307674368000.0 + r2 * (1.0 / 355687428096000.0))
                            )
                        )
                    )
                )
            )
        )
    )
    cp = 1.0 + r2 * (
        -0.5
        + r2
        * (
            1.0 / 24.0
            + r2
            * (
                -1.0 / 720.0
                + r2
                * (
                    1.0 / 40320.0
                    + r2
                    * (
                        -1.0 / 3628800.0
                        + r2
                        * (
                            1.0 / 479001600.0
                            + r2 * (-1.0 / 87178291200.0 + r2 * (1.0 / 20922789888000.0))
                        )
                    )
                )
            )
        )
    )
    q = kf - 4.0 * math.floor(kf * 0.25)  # the quadrant, 0..3, as a float
    odd = (q == 1.0) | (q == 3.0)
    sn = cp if odd else sp
    cs = sp if odd else cp
    if q >= 2.0:
        sn = -sn
    if (q == 1.0) | (q == 2.0):
        cs = -cs
    return sn, cs


@nb.njit(cache=True, inline="always", error_model="numpy")
def wrap_near(x):  # type: ignore[no-untyped-def]
    """wrap for |x| < 3 pi (a wrapped angle plus a step, or a difference of two) by selects,
    so a loop using it vectorises; equal to ``wrap`` to an ulp of pi."""
    two_pi = 2.0 * math.pi
    y = x - two_pi if x >= math.pi else x
    return y + two_pi if y < -math.pi else y


@nb.njit(cache=True, inline="always", error_model="numpy")
def _ldl3(p00, p01, p02, p11, p12, p22, e0, e1, e2, rtol):  # type: ignore[no-untyped-def]
    """(e^T P^-1 e, ok) by P = L D L^T in the order of entries.ldl_quadratic (n = 3)."""
    scale = p00
    if p11 > scale:
        scale = p11
    if p22 > scale:
        scale = p22
    floor = max(scale, 2.2250738585072014e-308) * rtol
    d0 = p00
    ok = d0 > floor
    if not ok:
        d0 = 1.0
    l10 = p01 / d0
    l20 = p02 / d0
    d1 = p11 - (l10 * l10) * d0
    if not d1 > floor:
        ok = False
        d1 = 1.0
    l21 = (p12 - (l20 * l10) * d0) / d1
    d2 = p22 - (l20 * l20) * d0 - (l21 * l21) * d1
    if not d2 > floor:
        ok = False
        d2 = 1.0
    y0 = e0
    y1 = e1 - l10 * y0
    y2 = e2 - (l20 * y0 + l21 * y1)
    return (y0 * y0) / d0 + (y1 * y1) / d1 + (y2 * y2) / d2, ok


# atan on [0, 1] (Cephes atan's reduction and rational approximation: 1 ulp) and an
# atan2 built from it by selects (2 ulp of libm's, tested), so an update vectorises.
_AT_P0 = -8.750608600031904122785e-1
_AT_P1 = -1.615753718733365076637e1
_AT_P2 = -7.500855792314704667340e1
_AT_P3 = -1.228866684490136173410e2
_AT_P4 = -6.485021904942025371773e1
_AT_Q0 = 2.485846490142306297962e1
_AT_Q1 = 1.650270098316988542046e2
_AT_Q2 = 4.328810604912902668951e2
_AT_Q3 = 4.853903996359136964868e2
_AT_Q4 = 1.945506571482613964425e2
_AT_MOREBITS = 6.123233995736765886130e-17


@nb.njit(cache=True, inline="always", error_model="numpy")
def atan2v(y, x):  # type: ignore[no-untyped-def]
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    lo = ax if swap else ay
    hi = ay if swap else ax
    hs = hi if hi > 0.0 else 1.0
    t = lo / hs  # in [0, 1]; 0 at the origin, as atan2(0, 0)
    big = t > 0.66
    ub = (t - 1.0) / (t + 1.0)
    u = ub if big else t
    z = u * u
    p = (((_AT_P0 * z + _AT_P1) * z + _AT_P2) * z + _AT_P3) * z + _AT_P4
    q = ((((z + _AT_Q0) * z + _AT_Q1) * z + _AT_Q2) * z + _AT_Q3) * z + _AT_Q4
    a = u * (z * p / q) + u
    ab = 0.25 * math.pi + (a + 0.5 * _AT_MOREBITS)
    a = ab if big else a
    a_s = 0.5 * math.pi - a
    a = a_s if swap else a
    a_x = math.pi - a
    a = a_x if x < 0.0 else a
    na = -a
    return na if y < 0.0 else a


@nb.njit(cache=True, inline="always", error_model="numpy")
def wrap_v(x):  # type: ignore[no-untyped-def]
    """wrap by selects for any x: wrap_near's result for |x| < 3 pi (where it is exact),
    x - 2 pi floor((x + pi) / 2 pi) beyond (within ulps of 2 pi k of the fmod form)."""
    two_pi = 2.0 * math.pi
    g = x - two_pi * math.floor((x + math.pi) / two_pi)
    g = g - two_pi if g >= math.pi else g
    g = g + two_pi if g < -math.pi else g
    return wrap_near(x) if abs(x) < 3.0 * math.pi else g


@nb.njit(cache=True, inline="always", error_model="numpy")
def _update_lane(  # type: ignore[no-untyped-def]
    M, P, Q, G, RUN, b, ok, nu0, nu1, h00, h01, h02, h10, h11, h12, r00, r01, r10, r11
):  # fmt: skip
    """The EKF update of lane b (n = 3, m = 2) in straight-line arithmetic: Cholesky of
    S, gain, NIS, Joseph form; a lane with ok false (or S not positive) keeps its prior."""
    m0 = M[0, b]
    m1 = M[1, b]
    m2 = M[2, b]
    p00 = P[0, b]
    p01 = P[1, b]
    p02 = P[2, b]
    p11 = P[3, b]
    p12 = P[4, b]
    p22 = P[5, b]
    hp00 = h00 * p00 + h01 * p01 + h02 * p02  # H P
    hp01 = h00 * p01 + h01 * p11 + h02 * p12
    hp02 = h00 * p02 + h01 * p12 + h02 * p22
    hp10 = h10 * p00 + h11 * p01 + h12 * p02
    hp11 = h10 * p01 + h11 * p11 + h12 * p12
    hp12 = h10 * p02 + h11 * p12 + h12 * p22
    s00 = hp00 * h00 + hp01 * h01 + hp02 * h02 + r00
    s01 = hp00 * h10 + hp01 * h11 + hp02 * h12 + r01
    s11 = hp10 * h10 + hp11 * h11 + hp12 * h12 + r11
    ok = ok & (s00 > 0.0)
    l00 = math.sqrt(s00 if ok else 1.0)
    l10 = s01 / l00
    dd = s11 - l10 * l10
    ok = ok & (dd > 0.0)
    l11 = math.sqrt(dd if ok else 1.0)
    y0 = hp00 / l00  # the gain, column by column: K^T = S^-1 H P
    k01 = ((hp10 - l10 * y0) / l11) / l11
    k00 = (y0 - l10 * k01) / l00
    y0 = hp01 / l00
    k11 = ((hp11 - l10 * y0) / l11) / l11
    k10 = (y0 - l10 * k11) / l00
    y0 = hp02 / l00
    k21 = ((hp12 - l10 * y0) / l11) / l11
    k20 = (y0 - l10 * k21) / l00
    y0 = nu0 / l00
    y1 = (nu1 - l10 * y0) / l11
    nis = y0 * y0 + y1 * y1
    # Joseph: (I - K H) P (I - K H)^T + K R K^T, the upper triangle
    i00 = 1.0 - (k00 * h00 + k01 * h10)
    i01 = -(k00 * h01 + k01 * h11)
    i02 = -(k00 * h02 + k01 * h12)
    i10 = -(k10 * h00 + k11 * h10)
    i11 = 1.0 - (k10 * h01 + k11 * h11)
    i12 = -(k10 * h02 + k11 * h12)
    i20 = -(k20 * h00 + k21 * h10)
    i21 = -(k20 * h01 + k21 * h11)
    i22 = 1.0 - (k20 * h02 + k21 * h12)
    t00 = i00 * p00 + i01 * p01 + i02 * p02  # T = (I - K H) P
    t01 = i00 * p01 + i01 * p11 + i02 * p12
    t02 = i00 * p02 + i01 * p12 + i02 * p22
    t10 = i10 * p00 + i11 * p01 + i12 * p02
    t11 = i10 * p01 + i11 * p11 + i12 * p12
    t12 = i10 * p02 + i11 * p12 + i12 * p22
    t20 = i20 * p00 + i21 * p01 + i22 * p02
    t21 = i20 * p01 + i21 * p11 + i22 * p12
    t22 = i20 * p02 + i21 * p12 + i22 * p22
    kr00 = k00 * r00 + k01 * r10  # K R
    kr01 = k00 * r01 + k01 * r11
    kr10 = k10 * r00 + k11 * r10
    kr11 = k10 * r01 + k11 * r11
    kr20 = k20 * r00 + k21 * r10
    kr21 = k20 * r01 + k21 * r11
    q00 = (t00 * i00 + t01 * i01 + t02 * i02) + (kr00 * k00 + kr01 * k01)
    q01 = (t00 * i10 + t01 * i11 + t02 * i12) + (kr00 * k10 + kr01 * k11)
    q02 = (t00 * i20 + t01 * i21 + t02 * i22) + (kr00 * k20 + kr01 * k21)
    q11 = (t10 * i10 + t11 * i11 + t12 * i12) + (kr10 * k10 + kr11 * k11)
    q12 = (t10 * i20 + t11 * i21 + t12 * i22) + (kr10 * k20 + kr11 * k21)
    q22 = (t20 * i20 + t21 * i21 + t22 * i22) + (kr20 * k20 + kr21 * k21)
    nm0 = m0 + (k00 * nu0 + k01 * nu1)
    nm1 = m1 + (k10 * nu0 + k11 * nu1)
    nm2 = wrap_v(m2 + (k20 * nu0 + k21 * nu1))
    M[0, b] = nm0 if ok else m0
    M[1, b] = nm1 if ok else m1
    M[2, b] = nm2 if ok else m2
    P[0, b] = q00 if ok else p00
    P[1, b] = q01 if ok else p01
    P[2, b] = q02 if ok else p02
    P[3, b] = q11 if ok else p11
    P[4, b] = q12 if ok else p12
    P[5, b] = q22 if ok else p22
    g = 1.0 if ok else 0.0
    Q[b] = nis if ok else 0.0
    G[b] = g
    RUN[2, b] += nis if ok else 0.0
    RUN[3, b] += g


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel_dd_lanes(  # type: ignore[no-untyped-def]
    N, sensor_kind, K, every, dt, wheel, Lw, Sw, C, landmark, Lz, R, x0, L0, P0, src,
    bsum, bcnt, bnis, bnis_cnt, runs, block, rtol,
):  # fmt: skip
    """Differential drive + one 2-component sensor, the runs of a block as lanes
    (time-major draws): truth, predict, update (a lane whose update is skipped, at
    the landmark or with S not positive, keeps its prior by selects) and NEES are
    loops the compiler vectorises; the per-step block sums by _sum8."""
    v = wheel[0]
    om = wheel[1]
    T2 = dt * dt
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
                    c = CS[2, b]
                    s = CS[3, b]
                    a = -dt * v * s
                    bb = dt * v * c
                    p00 = P[0, b]
                    p01 = P[1, b]
                    p02 = P[2, b]
                    p11 = P[3, b]
                    p12 = P[4, b]
                    p22 = P[5, b]
                    P[2, b] = p02 + a * p22 + T2 * c * svw
                    P[4, b] = p12 + bb * p22 + T2 * s * svw
                    P[5, b] = p22 + T2 * sw
                    P[0, b] = p00 + 2.0 * a * p02 + a * a * p22 + T2 * c * c * sv
                    P[1, b] = p01 + a * p12 + bb * (p02 + a * p22) + T2 * c * s * sv
                    P[3, b] = p11 + 2.0 * bb * p12 + bb * bb * p22 + T2 * s * s * sv
                    M[0, b] = M[0, b] + dt * v * c
                    M[1, b] = M[1, b] + dt * v * s
                    M[2, b] = wrap_near(M[2, b] + dt * om)
                if k % every == 0:
                    Za, tz, cz = noise_update(src, u_idx, r0, B, Z, STZ)
                    if sensor_kind == 1:
                        for b in range(B):  # vector: the update of every lane
                            n0 = Za[tz, 0, cz + b]
                            n1 = Za[tz, 1, cz + b]
                            ddx = lx - X[0, b]
                            ddy = ly - X[1, b]
                            z0 = math.sqrt(ddx * ddx + ddy * ddy)
                            z1 = wrap_v(atan2v(ddy, ddx) - X[2, b])
                            z0 += z00 * n0 + z01 * n1
                            z1 = wrap_v(z1 + (z10 * n0 + z11 * n1))
                            ddx = lx - M[0, b]
                            ddy = ly - M[1, b]
                            qq = ddx * ddx + ddy * ddy
                            rho = math.sqrt(qq)
                            ok = rho >= LANDMARK_EPSILON
                            qs = qq if ok else 1.0
                            rs = rho if ok else 1.0
                            nu0 = z0 - rho
                            nu1 = wrap_v(z1 - wrap_v(atan2v(ddy, ddx) - M[2, b]))
                            _update_lane(M, P, Q, G, RUN, b, ok, nu0, nu1, -ddx / rs,
                                         -ddy / rs, 0.0, ddy / qs, -ddx / qs, -1.0,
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
                    bnis[blk, u_idx] += _sum8(Q, B)
                    bnis_cnt[blk, u_idx] += int(_sum8(G, B))
                    u_idx += 1
            for b in range(B):  # NEES and squared errors
                e_0 = X[0, b] - M[0, b]
                e_1 = X[1, b] - M[1, b]
                e_2 = wrap_near(X[2, b] - M[2, b])
                qv, ok = _ldl3(P[0, b], P[1, b], P[2, b], P[3, b], P[4, b], P[5, b],
                               e_0, e_1, e_2, rtol)  # fmt: skip
                Q[b] = qv if ok else 0.0
                G[b] = 1.0 if ok else 0.0
                SP[b] = e_0 * e_0 + e_1 * e_1
                SH[b] = e_2 * e_2
            bsum[blk, 1, k] += _sum8(SP, B)
            bsum[blk, 2, k] += _sum8(SH, B)
            bsum[blk, 0, k] += _sum8(Q, B)
            bcnt[blk, k] += int(_sum8(G, B))
            if k > 0:
                for b in range(B):
                    RUN[0, b] += Q[b]
                    RUN[1, b] += G[b]
                    RUN[4, b] += SP[b]
                    RUN[5, b] += SH[b]
        for i in range(6):
            for b in range(B):
                runs[i, r0 + b] += RUN[i, b]


# The noise of the lane kernels comes from `src`, a tuple (mode, e0, w, ez, e_words,
# w_words, z_words, ki, wi, fi, r_tail, inv_r): mode 0 reads draws already made
# (time-major e0 (n, N), w (K, nw, N), ez (M, m, N)); mode 1 draws them in the kernel,
# each lane from its own streams (words (N, 4)), numpy's generator compiled (_rng),
# so the two modes give the same bits and mode 1 never writes the draws to memory.


@nb.njit(cache=True)
def noise_start(src, r0, B, n, nw, m):  # type: ignore[no-untyped-def]
    """A block's noise buffers (E0 (n, B), W (nw, B), Z (m, B)) and stream states
    (STW, STZ (4, B), mode 1), with the initial-state normals of lanes r0.. in E0."""
    E0 = np.empty((n, B))
    W = np.empty((1, nw, B))
    Z = np.empty((1, m, B))
    STW = np.empty((4, B), dtype=np.uint64)
    STZ = np.empty((4, B), dtype=np.uint64)
    if src[0] == 0:
        e0 = src[1]
        for i in range(E0.shape[0]):
            for b in range(B):
                E0[i, b] = e0[i, r0 + b]
    else:
        ste = np.empty((4, B), dtype=np.uint64)
        lanes_seed(src[4], r0, B, ste)
        lanes_fill(ste, E0, B, src[7], src[8], src[9], src[10], src[11])
        lanes_seed(src[5], r0, B, STW)
        lanes_seed(src[6], r0, B, STZ)
    return E0, W, Z, STW, STZ


@nb.njit(cache=True)
def _noise_rows(src, drawn, t, r0, B, BUF, ST):  # type: ignore[no-untyped-def]
    """Where time index t of the lanes' noise is: (array, t, first run) to read it as
    array[t, j, first + b]. Mode 0: the drawn array itself (no copy); mode 1: BUF
    (1, c, B), filled from the lane streams ST."""
    if src[0] == 0:
        return drawn, t, r0
    lanes_fill(ST, BUF[0], B, src[7], src[8], src[9], src[10], src[11])
    return BUF, 0, 0


@nb.njit(cache=True)
def noise_step(src, k, r0, B, W, STW):  # type: ignore[no-untyped-def]
    """Step k's process normals of the lanes: (array, t, first run), see _noise_rows."""
    return _noise_rows(src, src[2], k - 1, r0, B, W, STW)


@nb.njit(cache=True)
def noise_update(src, u, r0, B, Z, STZ):  # type: ignore[no-untyped-def]
    """Update u's measurement normals of the lanes: (array, t, first run)."""
    return _noise_rows(src, src[3], u, r0, B, Z, STZ)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _sum8(a, B):  # type: ignore[no-untyped-def]
    """Sum of a[:B] with eight interleaved partial sums: a fixed order (so the result
    depends only on the block's values) and eight independent chains (so the sum is
    not bound by the latency of one add chain, which in run order it is)."""
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
    B8 = B - B % 8
    for b in range(0, B8, 8):
        s0 += a[b]
        s1 += a[b + 1]
        s2 += a[b + 2]
        s3 += a[b + 3]
        s4 += a[b + 4]
        s5 += a[b + 5]
        s6 += a[b + 6]
        s7 += a[b + 7]
    for b in range(B8, B):
        s0 += a[b]
    return ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))


@nb.njit(cache=True, parallel=True, error_model="numpy")
def kernel_lti2_lanes(  # type: ignore[no-untyped-def]
    N, K, every, dt, A, Bu, Lw, C, Lz, x0, L0, src, Kg, Sinv, Pinv, nees_ok,
    bsum, bcnt, bnis, bnis_cnt, runs, block,
):  # fmt: skip
    """kernel_lti_lanes written out for n = m = nw = 2 (q1): one pass over the lanes of
    a block per step, the state of a lane in registers, the constant matrices in
    scalars; the per-step block sums by _sum8. NEES/NIS counts are the same for every
    run of an LTI model (the covariance is), so they are added once per block."""
    a00, a01, a10, a11 = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    c00, c01, c10, c11 = dt * Lw[0, 0], dt * Lw[0, 1], dt * Lw[1, 0], dt * Lw[1, 1]
    h00, h01, h10, h11 = C[0, 0], C[0, 1], C[1, 0], C[1, 1]
    z00, z01, z10, z11 = Lz[0, 0], Lz[0, 1], Lz[1, 0], Lz[1, 1]
    u0 = Bu[0]
    u1 = Bu[1]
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
                bnis[blk, u_idx] += _sum8(Q, B)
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
                bsum[blk, 0, k] += _sum8(Q, B)
                bcnt[blk, k] += B
            else:
                for b in range(B):
                    d0 = X0[b] - M0[b]
                    d1 = X1[b] - M1[b]
                    sp = d0 * d0 + d1 * d1
                    SP[b] = sp
                    if k > 0:
                        RP[b] += sp
            bsum[blk, 1, k] += _sum8(SP, B)
        for b in range(B):
            runs[0, r0 + b] += RN[b]
            runs[1, r0 + b] += n_ok
            runs[2, r0 + b] += RI[b]
            runs[3, r0 + b] += U
            runs[4, r0 + b] += RP[b]

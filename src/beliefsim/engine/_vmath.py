"""Straight-line maths the lane kernels inline (numba has no vector libm): wraps, sin/cos,
atan2, the 3x3 L D L^T NEES, fixed-order block sums. Importing it sets the LLVM option
the kernels' vectorised loops need.
"""

from __future__ import annotations

import math

import llvmlite.binding as _llvm
import numba as nb
import numpy as np

from beliefsim.engine._forms import kalman_update_3x2_form, range_bearing_form
from beliefsim.entries import ldl3_form
from beliefsim.models.motion import diff_drive_prior

# LLVM's loop vectoriser gives up on a loop that needs more than 128 run-time alias
# checks, and each row of a 2-D array counts as a pointer of its own: the update loop
# of kernel_dd_lanes (a dozen rows of five arrays) would stay scalar. The limit is a
# process-wide LLVM option; it only lets loops that are already legal be vectorised
# behind more checks. Set once, when this module (which every kernel module imports) is imported.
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
def _pick(c, a, b):  # type: ignore[no-untyped-def]
    return a if c else b


@nb.njit(cache=True, inline="always", error_model="numpy")
def _biggest(a, b):  # type: ignore[no-untyped-def]
    return a if a > b else b


#: (e^T P^-1 e, ok) by P = L D L^T for n = 3: the numpy batch's own formula
#: (entries.ldl3_form) with scalar selects, inlined into a lane's loop.
ldl3 = nb.njit(cache=True, inline="always", error_model="numpy")(ldl3_form(_pick, _biggest))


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
def sum8(a, B):  # type: ignore[no-untyped-def]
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


#: The differential drive's EKF prior, the models' own formula (models/motion.py)
#: compiled to inline into a kernel's loop: the one-run path, the numpy batch and the
#: compiled lanes run the same arithmetic.
dd_prior = nb.njit(cache=True, inline="always", error_model="numpy")(diff_drive_prior)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _sqrt(x):  # type: ignore[no-untyped-def]
    return math.sqrt(x)


#: The Kalman update of one lane, n = 3 (heading wrapped), m = 2: the numpy batch's own
#: formula (entries.kalman_update, its straight-line form generated by engine._trace)
#: with scalar selects.
kalman_update_3x2 = nb.njit(cache=True, inline="always", error_model="numpy")(
    kalman_update_3x2_form(_pick, _sqrt, wrap_v)
)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _hypot(a, b):  # type: ignore[no-untyped-def]
    return math.sqrt(a * a + b * b)  # libm's hypot does not vectorise; no overflow here


#: RangeBearing's h, H and singularity at one lane's state (generated from its batch
#: forms by engine._trace), with the lanes' hypot, atan2 and wrap.
range_bearing = nb.njit(cache=True, inline="always", error_model="numpy")(
    range_bearing_form(_pick, _sqrt, wrap_v, _hypot, atan2v)
)

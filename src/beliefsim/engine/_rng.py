"""numpy's PCG64 and its ziggurat normal, compiled (numba), bit for bit.

The one-run path draws each run's normals with ``Generator(PCG64(child))``
from its own SeedSequence children; the batched engine must reproduce them.
numpy draws about 90 M normals per second per core, but setting a Generator's
state from Python for every stream of every run costs more than the drawing,
and holds the GIL. Here the same arithmetic runs compiled, over the runs of a
chunk in parallel:

- PCG64 (``pcg_setseq_128_xsl_rr_64``): a 128-bit LCG ``s = s * M + inc``,
  then the output ``rotr64(hi ^ lo, hi >> 58)``, in pairs of uint64 words;
  its seeding from the four SeedSequence words as ``pcg64_set_seed`` does;
- numpy's 256-strip ziggurat (``random_standard_normal``) with numpy's own
  tables, which ``ziggurat_tables`` reads out of the installed numpy at first
  use (see there), so nothing here can drift from the numpy that the one-run
  path uses. A test holds millions of draws, tail and wedge cases included,
  to numpy's to the bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from beliefsim.engine.seeding import MASK128, PCG_MULT

_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_MULT_HI = np.uint64(PCG_MULT >> 64)
_MULT_LO = np.uint64(PCG_MULT & 0xFFFFFFFFFFFFFFFF)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)


@nb.njit(cache=True, inline="always")
def _mul64(a, b):  # type: ignore[no-untyped-def]
    """The 128-bit product of two uint64 as (hi, lo)."""
    a_lo = a & _M32
    a_hi = a >> _S32
    b_lo = b & _M32
    b_hi = b >> _S32
    p0 = a_lo * b_lo
    p1 = a_lo * b_hi
    p2 = a_hi * b_lo
    p3 = a_hi * b_hi
    mid = (p0 >> _S32) + (p1 & _M32) + (p2 & _M32)
    lo = (p0 & _M32) | (mid << _S32)
    hi = p3 + (p1 >> _S32) + (p2 >> _S32) + (mid >> _S32)
    return hi, lo


@nb.njit(cache=True, inline="always")
def _step(sh, sl, ih, il):  # type: ignore[no-untyped-def]
    """One LCG step: (sh, sl) * MULT + (ih, il) mod 2^128."""
    hi, lo = _mul64(sl, _MULT_LO)
    hi = hi + sh * _MULT_LO + sl * _MULT_HI
    lo2 = lo + il
    carry = _ONE if lo2 < lo else _ZERO
    return hi + ih + carry, lo2


@nb.njit(cache=True, inline="always")
def _output(sh, sl):  # type: ignore[no-untyped-def]
    rot = sh >> np.uint64(58)
    x = sh ^ sl
    return (x >> rot) | (x << ((np.uint64(64) - rot) & np.uint64(63)))


@nb.njit(cache=True)
def seed_state(s0, s1, i0, i1):  # type: ignore[no-untyped-def]
    """PCG64's state (sh, sl, ih, il) from SeedSequence.generate_state(4, uint64).

    ``pcg64_set_seed``: initstate = (s0, s1), inc = (i0, i1) << 1 | 1; state 0,
    one step, add initstate, one step.
    """
    ih = (i0 << _ONE) | (i1 >> np.uint64(63))
    il = (i1 << _ONE) | _ONE
    sh, sl = _step(_ZERO, _ZERO, ih, il)
    lo = sl + s1
    carry = _ONE if lo < sl else _ZERO
    sh = sh + s0 + carry
    sh, sl = _step(sh, lo, ih, il)
    return sh, sl, ih, il


@nb.njit(cache=True, inline="always")
def _double(sh, sl):  # type: ignore[no-untyped-def]
    """next_double from a state already stepped: (output >> 11) * 2^-53."""
    return float(_output(sh, sl) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@nb.njit(cache=True, inline="always")
def _zig(sh, sl, ih, il, ki, wi, fi, r_tail, inv_r):  # type: ignore[no-untyped-def]
    """One of numpy's standard normals from the stream in state (sh, sl) with increment
    (ih, il): returns (x, sh, sl). random_standard_normal written out: 99% of the
    draws take the first exit; the tail (strip 0, Marsaglia's method with 1 - U so
    that log(0) never occurs) and the wedges (strips 1-255, one uniform against the
    density) retry with fresh words as numpy does."""
    mask52 = np.uint64(0x000FFFFFFFFFFFFF)
    while True:
        sh, sl = _step(sh, sl, ih, il)
        w = _output(sh, sl)
        idx = np.int64(w & np.uint64(0xFF))
        w = w >> np.uint64(8)
        rabs = (w >> _ONE) & mask52
        x = float(rabs) * wi[idx]
        if (w & _ONE) == _ONE:
            x = -x
        if rabs < ki[idx]:
            return x, sh, sl
        if idx == 0:
            while True:
                sh, sl = _step(sh, sl, ih, il)
                xx = -inv_r * math.log1p(-_double(sh, sl))
                sh, sl = _step(sh, sl, ih, il)
                yy = -math.log1p(-_double(sh, sl))
                if yy + yy > xx * xx:
                    break
            if ((rabs >> np.uint64(8)) & _ONE) == _ONE:
                return -(r_tail + xx), sh, sl
            return r_tail + xx, sh, sl
        sh, sl = _step(sh, sl, ih, il)
        if (fi[idx - 1] - fi[idx]) * _double(sh, sl) + fi[idx] < math.exp(-0.5 * x * x):
            return x, sh, sl


@nb.njit(cache=True)
def fill_normals(words, r, out, ki, wi, fi, r_tail, inv_r):  # type: ignore[no-untyped-def]
    """Seed PCG64 from words[r] and fill out (flat) with numpy's standard normals
    (the state in four scalars: no array reference moves inside the loop)."""
    sh, sl, ih, il = seed_state(words[r, 0], words[r, 1], words[r, 2], words[r, 3])
    for i in range(out.shape[0]):
        x, sh, sl = _zig(sh, sl, ih, il, ki, wi, fi, r_tail, inv_r)
        out[i] = x


@nb.njit(cache=True)
def lanes_seed(words, r0, B, ST):  # type: ignore[no-untyped-def]
    """ST[:, b] = the PCG64 state of run r0 + b's stream (words: (N, 4))."""
    for b in range(B):
        r = r0 + b
        sh, sl, ih, il = seed_state(words[r, 0], words[r, 1], words[r, 2], words[r, 3])
        ST[0, b] = sh
        ST[1, b] = sl
        ST[2, b] = ih
        ST[3, b] = il


@nb.njit(cache=True)
def lanes_fill(ST, OUT, B, ki, wi, fi, r_tail, inv_r):  # type: ignore[no-untyped-def]
    """OUT[:, b] = the next OUT.shape[0] normals of lane b's stream (states ST (4, B))."""
    c = OUT.shape[0]
    for b in range(B):
        sh, sl, ih, il = ST[0, b], ST[1, b], ST[2, b], ST[3, b]
        for j in range(c):
            x, sh, sl = _zig(sh, sl, ih, il, ki, wi, fi, r_tail, inv_r)
            OUT[j, b] = x
        ST[0, b] = sh
        ST[1, b] = sl


@nb.njit(cache=True, inline="always")
def _group(words, g0, g1, buf, out, ki, wi, fi, r_tail, inv_r):  # type: ignore[no-untyped-def]
    """Runs g0..g1 of one stream kind: their normals into buf's rows, then out (T, c, N)."""
    T, c = out.shape[0], out.shape[1]
    for r in range(g0, g1):
        fill_normals(words, r, buf[r - g0, : T * c], ki, wi, fi, r_tail, inv_r)
    for t in range(T):
        for j in range(c):
            for r in range(g0, g1):
                out[t, j, r] = buf[r - g0, t * c + j]


@nb.njit(cache=True, parallel=True)
def draw_time_major(  # type: ignore[no-untyped-def]
    w_words, e_words, z_words, e0, w, z, block, ki, wi, fi, r_tail, inv_r
):  # fmt: skip
    """Every run's normals from its own streams, written time-major (one sensor).

    w_words, e_words, z_words (N, 4): the SeedSequence words of each run's
    process, initial-state and sensor streams; e0 (1, n, N), w (K, nw, N), z (M, m, N).
    The runs of a block go GROUP at a time: their normals, in the one-run path's
    order, into a buffer, then out row by row. Written run by run, each normal of
    a run would land on a page of its own (rows are N * 8 bytes apart) and the
    TLB misses would cost more than the drawing.
    """
    N = w.shape[2]
    L = max(w.shape[0] * w.shape[1], z.shape[0] * z.shape[1], e0.shape[1])
    for blk in nb.prange((N + block - 1) // block):
        buf = np.empty((GROUP, L))
        r_end = min(N, (blk + 1) * block)
        for g0 in range(blk * block, r_end, GROUP):
            g1 = min(r_end, g0 + GROUP)
            _group(e_words, g0, g1, buf, e0, ki, wi, fi, r_tail, inv_r)
            _group(w_words, g0, g1, buf, w, ki, wi, fi, r_tail, inv_r)
            _group(z_words, g0, g1, buf, z, ki, wi, fi, r_tail, inv_r)


GROUP = 32
_TABLES: tuple[np.ndarray, np.ndarray, np.ndarray, float, float] | None = None
_MISMATCH: str | None = None


def ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """(ki, wi, fi, r, 1/r) of the installed numpy's normal ziggurat, read from numpy.

    A PCG64 whose state is set so that its next output is a chosen word makes
    numpy's ``standard_normal`` reveal its tables: with the word
    idx | rabs << 9 (sign 0), the result is rabs * wi[idx] and exactly one word
    is used when rabs < ki[idx]. So rabs = 1 gives wi[idx] exactly, and a
    bisection on rabs finds ki[idx] (about 13,000 draws, some 50 ms, once per
    process). fi[i] = exp(-wi[i]^2 2^104 / 2), the density at each strip's edge,
    with fi[0] = 1, and r = wi[255] 2^52; a test draws millions of normals
    through the tail and the wedges against numpy's own.
    """
    global _TABLES, _MISMATCH
    if _TABLES is not None:
        return _TABLES
    if _MISMATCH is not None:
        raise GeneratorMismatch(_MISMATCH)
    inv_mult = pow(PCG_MULT, -1, 1 << 128)
    inc = 1
    bg = np.random.PCG64(0)
    gen = np.random.Generator(bg)

    def draw(word: int) -> tuple[float, bool]:
        # the state after one step is `word` itself (high half 0: no rotation)
        state = ((word - inc) * inv_mult) & MASK128
        bg.state = {
            "bit_generator": "PCG64",
            "state": {"state": state, "inc": inc},
            "has_uint32": 0,
            "uinteger": 0,
        }
        x = float(gen.standard_normal())
        return x, bg.state["state"]["state"] == word

    wi = np.empty(256)
    ki = np.empty(256, dtype=np.uint64)
    for idx in range(256):
        wi[idx] = draw(idx | (1 << 9))[0]
        lo, hi = 0, 1 << 52  # fast path for rabs < ki: the least rabs that is not
        while lo < hi:
            mid = (lo + hi) // 2
            if draw(idx | (mid << 9))[1]:
                lo = mid + 1
            else:
                hi = mid
        ki[idx] = lo
    fi = np.exp(-0.5 * (wi * 2.0**52) ** 2)
    fi[0] = 1.0
    r = float(wi[255] * 2.0**52)
    tables = (ki, wi, fi, r, 1.0 / r)
    try:
        _check(tables)
    except GeneratorMismatch as e:
        _MISMATCH = str(e)  # once per process
        raise
    _TABLES = tables
    return _TABLES


class GeneratorMismatch(RuntimeError):
    """The installed numpy's normals are not the compiled copy's (a numpy that changed
    its generator): the engine then draws with numpy itself."""


def _check(tables: tuple[np.ndarray, np.ndarray, np.ndarray, float, float]) -> None:
    """Draw 50,000 normals both ways from a fixed stream; any differing bit raises
    GeneratorMismatch (the tests draw millions, tail included; this guards a run)."""
    ss = np.random.SeedSequence(20261213)
    ref = np.random.Generator(np.random.PCG64(ss)).standard_normal(50_000)
    got = np.empty_like(ref)
    fill_normals(ss.generate_state(4, np.uint64).reshape(1, 4), 0, got, *tables)
    if not np.array_equal(got.view(np.uint64), ref.view(np.uint64)):
        raise GeneratorMismatch(
            f"numpy {np.__version__}'s standard_normal differs from beliefsim's compiled "
            "copy; drawing with numpy instead"
        )

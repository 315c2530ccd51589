"""The run streams of many seeds at once, bit for bit those of ``sim.streams``.

``make_streams(seed, S)`` builds ``Generator(PCG64(c))`` for the children c of
``SeedSequence(seed).spawn(3 + S)``: about 40 us of Python-level object
creation per run, more than drawing its normals. Here the SeedSequence hash
(numpy's ``bit_generator.pyx``: entropy words, the spawn key, a pool of four
32-bit words mixed with hashmix/mix, then ``generate_state``) runs vectorised
over all seeds of a chunk in uint32 arithmetic, and the PCG64 seeding
(``pcg64_set_seed``: state 0, inc = 2 seq + 1, one LCG step, add the initial
state, one step) in Python integers. One reused ``PCG64`` then takes each
stream's state in turn. Tests hold every state to numpy's own.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

INIT_A = np.uint32(0x43B0D7E5)
MULT_A = np.uint32(0x931E8875)
INIT_B = np.uint32(0x8B51F9DD)
MULT_B = np.uint32(0x58F38DED)
MIX_MULT_L = np.uint32(0xCA01F9DD)
MIX_MULT_R = np.uint32(0x4973F715)
XSHIFT = np.uint32(16)
POOL = 4
PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645
MASK128 = (1 << 128) - 1

U32 = NDArray[np.uint32]


def _entropy_words(seeds: NDArray[np.uint64], child: int) -> list[U32]:
    """The assembled entropy of SeedSequence(seed, spawn_key=(child,)): a list of word arrays.

    The seed as little-endian 32-bit words (as many as it needs, at least one),
    padded with zeros to the pool size (there is a spawn key), then the key.
    Seeds needing one word and seeds needing two are the same length after the
    padding, so every seed of a chunk has POOL + 1 words.
    """
    lo = (seeds & np.uint64(0xFFFFFFFF)).astype(np.uint32)
    hi = (seeds >> np.uint64(32)).astype(np.uint32)
    zero = np.zeros_like(lo)
    return [lo, hi, zero, zero, np.full_like(lo, child)]


def _hashmix(value: U32, h: list[np.uint32]) -> U32:
    value = value ^ h[0]
    h[0] = np.uint32(h[0] * MULT_A)
    value = value * h[0]
    return value ^ (value >> XSHIFT)


def _mix(x: U32, y: U32) -> U32:
    r: U32 = (MIX_MULT_L * x) - (MIX_MULT_R * y)
    out: U32 = r ^ (r >> XSHIFT)
    return out


def pool(seeds: NDArray[np.uint64], child: int) -> list[U32]:
    """The SeedSequence pool (4 words per seed) of child ``child`` of each seed."""
    ent = _entropy_words(seeds, child)
    h = [INIT_A]
    with np.errstate(over="ignore"):
        mixer = [_hashmix(ent[i], h) for i in range(POOL)]
        for i_src in range(POOL):
            for i_dst in range(POOL):
                if i_src != i_dst:
                    mixer[i_dst] = _mix(mixer[i_dst], _hashmix(mixer[i_src], h))
        for i_src in range(POOL, len(ent)):
            for i_dst in range(POOL):
                mixer[i_dst] = _mix(mixer[i_dst], _hashmix(ent[i_src], h))
    return mixer


def generate_state_u64(p: list[U32], n_words: int) -> NDArray[np.uint64]:
    """SeedSequence.generate_state(n_words, uint64) for every pool: (N, n_words)."""
    h = INIT_B
    words = []
    with np.errstate(over="ignore"):
        for i in range(2 * n_words):
            v = p[i % POOL] ^ h
            h = np.uint32(h * MULT_B)
            v = v * h
            words.append(v ^ (v >> XSHIFT))
    lo = np.stack(words[0::2], axis=1).astype(np.uint64)
    hi = np.stack(words[1::2], axis=1).astype(np.uint64)
    out: NDArray[np.uint64] = lo | (hi << np.uint64(32))
    return out


def pcg64_states(seeds: NDArray[np.uint64], child: int) -> list[tuple[int, int]]:
    """(state, inc) of PCG64(SeedSequence(seed).spawn(...)[child]) for each seed."""
    v = generate_state_u64(pool(seeds, child), 4).tolist()
    out = []
    for s0, s1, i0, i1 in v:
        initstate = (s0 << 64) | s1
        inc = ((((i0 << 64) | i1) << 1) | 1) & MASK128
        state = (inc) & MASK128  # state = 0 * MULT + inc
        state = (state + initstate) & MASK128
        state = (state * PCG_MULT + inc) & MASK128
        out.append((state, inc))
    return out


class StreamFactory:
    """Generators for the streams of many runs, set from precomputed PCG64 states."""

    def __init__(self) -> None:
        self.bit_generator = np.random.PCG64(0)
        self.generator = np.random.Generator(self.bit_generator)

    def use(self, state: tuple[int, int]) -> np.random.Generator:
        """The shared generator, now in the given stream's fresh state."""
        self.bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": state[0], "inc": state[1]},
            "has_uint32": 0,
            "uinteger": 0,
        }
        return self.generator

"""The steps.csv columns, in one place (SPEC, "The run record").

k, t, event, u_r, u_l, true_<s>..., est_<s>..., P_<a>_<b> (upper triangle, a <= b),
z_<m>..., nu_<m>..., nis, nees
"""

from __future__ import annotations

from collections.abc import Sequence


def cov_pairs(n: int) -> list[tuple[int, int]]:
    """Index pairs (a, b), a <= b, of the upper triangle of an n x n matrix, row by row."""
    return [(a, b) for a in range(n) for b in range(a, n)]


def columns(state_names: Sequence[str], measurement_names: Sequence[str]) -> list[str]:
    """The steps.csv header for these state and measurement names."""
    s = list(state_names)
    cols = ["k", "t", "event", "u_r", "u_l"]
    cols += [f"true_{x}" for x in s]
    cols += [f"est_{x}" for x in s]
    cols += [f"P_{s[a]}_{s[b]}" for a, b in cov_pairs(len(s))]
    cols += [f"z_{m}" for m in measurement_names]
    cols += [f"nu_{m}" for m in measurement_names]
    cols += ["nis", "nees"]
    return cols

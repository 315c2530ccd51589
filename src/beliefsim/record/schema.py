"""The steps.csv columns, in one place (SPEC, "The run record").

k, t, event, [sensor, landmark,] u_<input>..., true_<s>..., est_<s>...,
P_<a>_<b> (upper triangle, a <= b), z_<m>..., nu_<m>..., nis, nees

``sensor`` and ``landmark`` are there when the scenario has more than one sensor or a
landmark list (SPEC, "Your own world"); the seed presets keep the columns without them.
"""

from __future__ import annotations

from collections.abc import Sequence


def cov_pairs(n: int) -> list[tuple[int, int]]:
    """Index pairs (a, b), a <= b, of the upper triangle of an n x n matrix, row by row."""
    return [(a, b) for a in range(n) for b in range(a, n)]


def columns(
    state_names: Sequence[str],
    measurement_names: Sequence[str],
    labelled: bool = False,
    input_names: Sequence[str] = ("u_r", "u_l"),
) -> list[str]:
    """The steps.csv header for these state and measurement names (``labelled``: with
    the sensor and landmark columns)."""
    s = list(state_names)
    cols = ["k", "t", "event"] + (["sensor", "landmark"] if labelled else [])
    cols += list(input_names)
    cols += [f"true_{x}" for x in s]
    cols += [f"est_{x}" for x in s]
    cols += [f"P_{s[a]}_{s[b]}" for a, b in cov_pairs(len(s))]
    cols += [f"z_{m}" for m in measurement_names]
    cols += [f"nu_{m}" for m in measurement_names]
    cols += ["nis", "nees"]
    return cols

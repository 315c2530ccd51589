"""The steps.csv columns, in one place (SPEC, "The run record").

k, t, event, [sensor, landmark, [true_landmark,]] u_<input>..., true_<s>..., est_<s>...,
P_<a>_<b> (upper triangle, a <= b), z_<m>..., nu_<m>..., nis, nees[, nees_map]

``sensor`` and ``landmark`` are there when the scenario has more than one sensor or a
landmark list (SPEC, "Your own world"); the seed presets keep the columns without them.
A SLAM record (a sensor with ``estimate_landmarks``) adds ``true_landmark`` (the
truth's index of what was measured) and ``nees_map`` (the NEES of the whole state,
robot and placed landmarks); its state columns stay the robot's. map.csv and
map_trace.csv hold the map (MAP_COLUMNS, TRACE_COLUMNS).
"""

from __future__ import annotations

from collections.abc import Sequence

#: map.csv: one row per landmark the filter placed, its estimate at the end
MAP_COLUMNS = (
    "landmark", "x", "y", "P_x_x", "P_x_y", "P_y_y", "created_t", "updates", "true_landmark",
)  # fmt: skip
#: map_trace.csv: every placed landmark's estimate after each report of the SLAM sensor
TRACE_COLUMNS = ("k", "t", "landmark", "x", "y", "P_x_x", "P_x_y", "P_y_y")


def cov_pairs(n: int) -> list[tuple[int, int]]:
    """Index pairs (a, b), a <= b, of the upper triangle of an n x n matrix, row by row."""
    return [(a, b) for a in range(n) for b in range(a, n)]


def columns(
    state_names: Sequence[str],
    measurement_names: Sequence[str],
    labelled: bool = False,
    input_names: Sequence[str] = ("u_r", "u_l"),
    slam: bool = False,
    truly: bool | None = None,
) -> list[str]:
    """The steps.csv header for these state and measurement names (``labelled``: with
    the sensor and landmark columns; ``slam``: with nees_map; ``truly`` (default: as
    ``slam``): with true_landmark, which an unknown association has too)."""
    s = list(state_names)
    cols = ["k", "t", "event"] + (["sensor", "landmark"] if labelled else [])
    cols += ["true_landmark"] if (slam if truly is None else truly) else []
    cols += list(input_names)
    cols += [f"true_{x}" for x in s]
    cols += [f"est_{x}" for x in s]
    cols += [f"P_{s[a]}_{s[b]}" for a, b in cov_pairs(len(s))]
    cols += [f"z_{m}" for m in measurement_names]
    cols += [f"nu_{m}" for m in measurement_names]
    cols += ["nis", "nees"]
    cols += ["nees_map"] if slam else []
    return cols

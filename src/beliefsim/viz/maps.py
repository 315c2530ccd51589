"""The map of a SLAM record (RunRecord.slam): drawn on the trajectory figure, and the map
figure's error and consistency over time.

On the trajectory: the truth's landmarks faint (hollow stars: the filter is not given
them), each estimated landmark with its 95% ellipse, a thin line from the truth to
its estimate, and its id with the time it was placed. The map figure: the map's RMS
error against the RMS the filter claims (sqrt of the mean trace of the landmarks'
covariances), then the NEES of the whole state (robot and placed landmarks) with its
95% chi-square band for the dof of each step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from beliefsim.analysis.geometry import ellipse_points
from beliefsim.metrics import chi2_quantile
from beliefsim.record.model import RunRecord
from beliefsim.viz._mpl import SERIES, legend_outside, new_figure, why_no_nees

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

Labelled = Sequence[tuple[str, RunRecord]]

#: How faint the truth's landmarks are drawn beside the estimated map
TRUE_ALPHA = 0.45
#: A measurement paired with the wrong landmark, and a false report (clutter)
WRONG = "#c000c0"
CLUTTER = "0.55"
#: Past this many landmarks their labels hide the map: none is drawn (the legend says so)
MAX_LABELS = 40


def draw_true_landmarks(ax: Axes, truth: np.ndarray) -> None:
    """The truth's map, faint and hollow: it simulates and scores, the filter never sees it."""
    ax.plot(
        truth[:, 0], truth[:, 1], marker="*", ms=14, ls="", mfc="none", mec="0.35",
        alpha=TRUE_ALPHA, label="true landmarks (not given)", zorder=4,
    )  # fmt: skip


def draw_map(ax: Axes, rec: RunRecord, colour: str, label: str, first: bool = True) -> None:
    """Each landmark ``rec`` placed: its final estimate, 95% ellipse, a line from the
    truth where known, and its id with the time it was placed."""
    mp = rec.slam
    assert mp is not None
    placed = np.flatnonzero(mp.placed)
    if not len(placed):
        return
    t = rec.t
    M = mp.mean[placed]
    crowded = len(placed) > MAX_LABELS
    first = first and not crowded
    # a crowded map (Victoria Park's 151): thin, faint ellipses under the robot's path,
    # which they buried at full strength
    lw, alpha, z = (0.6, 0.45, 1.5) if crowded else (1.0, 1.0, 6)
    for j in placed.tolist():
        e = ellipse_points(mp.mean[j], mp.cov[j], 0.95)
        ax.plot(e[:, 0], e[:, 1], color=colour, lw=lw, alpha=alpha, zorder=z)
        if mp.truth is not None:
            ax.plot(*np.stack([mp.truth[j], mp.mean[j]]).T, color="k", lw=1.0, zorder=5)
        if first:  # one label per landmark: id (time placed)
            ax.annotate(
                f"{j} ({t[mp.created[j]]:.0f} s)", tuple(mp.mean[j]), xytext=(6, -12),
                textcoords="offset points", fontsize=7, color=colour, zorder=9,
                bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7},
            )  # fmt: skip  # over the ellipses, on a light backing: readable where they cross
    ax.plot(M[:, 0], M[:, 1], "+", color=colour, ms=8, mew=1.4, ls="", zorder=7,
            label=f"its map ({len(placed)}), 95% ellipses: {label}"
            + (" (id, time placed)" if first else ""))  # fmt: skip


def draw_associations(ax: Axes, rec: RunRecord) -> None:
    """With an unknown association: every false report where it puts its landmark (seen
    from the estimate before it), and each measurement paired with the wrong landmark
    as a ray in its own colour (record/association.py says which are wrong)."""
    from matplotlib.collections import LineCollection

    from beliefsim.record.association import association_rows

    sc = rec.scenario
    j = next((i for i, s in enumerate(sc.sensors) if s.association != "known"), None)
    if j is None or rec.true_landmark is None:
        return
    rows = association_rows(rec)
    idx = np.flatnonzero(rows["measured"])
    if not len(idx):
        return
    cols = list(sc.measurement_columns(j))  # range, bearing
    z = rec.z[idx][:, cols]
    prior = rec.mean[idx - 1]
    a = prior[:, 2] + z[:, 1]
    pts = prior[:, :2] + z[:, :1] * np.stack([np.cos(a), np.sin(a)], axis=1)
    false, wrong = rows["clutter"][idx], rows["wrong"][idx]
    rejected = int(np.sum(false & (rec.landmark[idx] < 0)))
    if false.any():
        said = f"false reports (clutter): {int(false.sum())}, {rejected} rejected"
        ax.plot(pts[false, 0], pts[false, 1], ".", color=CLUTTER, ms=3, ls="", zorder=3,
                label=said)  # fmt: skip
    if wrong.any():
        rays = np.stack([prior[wrong, :2], pts[wrong]], axis=1)
        ax.add_collection(
            LineCollection(list(rays), colors=WRONG, linewidths=0.7, alpha=0.7, zorder=8)
        )
        ax.plot(pts[wrong, 0], pts[wrong, 1], "x", color=WRONG, ms=6, mew=1.5, ls="", zorder=8,
                label=f"paired with the wrong landmark: {int(wrong.sum())}")  # fmt: skip


def map_figure(records: Labelled) -> Figure:
    """The map's error over time against what the filter claims, and the whole state's
    NEES with its band (records without a map are left out)."""
    mapped = [(i, label, rec) for i, (label, rec) in enumerate(records) if rec.slam is not None]
    scored = any(np.isfinite(rec.slam.nees_map).any() for _, _, rec in mapped if rec.slam)
    if scored:
        fig = new_figure(11, 7)
        top, bottom = fig.subplots(2, 1, sharex=True)
    else:  # no truth to score the state against: the map's error alone, saying why
        fig = new_figure(11, 4.5)
        top = fig.add_subplot()
    for i, label, rec in mapped:
        mp = rec.slam
        assert mp is not None
        colour = SERIES[i % len(SERIES)]
        t = rec.t[rec.step_end()][mp.trace_k]
        if mp.truth is not None:
            err = mp.trace_mean - mp.truth[None]
            sq = np.nanmean(np.sum(err * err, axis=2), axis=1)
            top.plot(t, np.sqrt(sq), color=colour, lw=1.4, label=f"map RMS error: {label}")
        claimed = np.nanmean(mp.trace_cov[:, :, 0, 0] + mp.trace_cov[:, :, 1, 1], axis=1)
        top.plot(t, np.sqrt(claimed), color=colour, lw=1.0, ls="--",
                 label=f"RMS the filter claims: {label}")  # fmt: skip
        if not scored:
            continue
        ends = rec.step_end()
        placed_at = np.searchsorted(np.sort(mp.created[mp.placed]), ends, side="right")
        dof = len(rec.state_names) + 2 * placed_at
        bottom.plot(rec.t[ends], mp.nees_map[ends], color=colour, lw=1.0,
                    label=f"NEES of robot and map: {label}")  # fmt: skip
        if i == mapped[0][0]:
            lo = [chi2_quantile(0.025, int(d)) for d in dof]
            hi = [chi2_quantile(0.975, int(d)) for d in dof]
            band = "95% band for its dof (3 + 2 per landmark placed)"
            bottom.fill_between(rec.t[ends], lo, hi, color="0.85", step="post", label=band)
    top.set(ylabel="landmark position (m)")
    top.set_ylim(bottom=0)
    top.grid(alpha=0.3)
    sc = records[0][1].scenario
    legend_outside(top, "right")
    if not scored:
        top.set(xlabel="t (s)")
        why = why_no_nees(mapped[0][2]) if mapped else "no map"
        top.set_title(f"{sc.name} (seed {sc.seed}): the map and its error (no NEES of robot "
                      f"and map: {why})")  # fmt: skip
        return fig
    top.set_title(f"{sc.name} (seed {sc.seed}): the map, its error and its consistency")
    bottom.set(xlabel="t (s)", ylabel="NEES (robot and placed landmarks)", yscale="log")
    bottom.grid(alpha=0.3)
    legend_outside(bottom, "right")
    return fig

"""The figures of a Monte Carlo record: ANEES, ANIS with their chi-square bands, RMSE."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.errors import BeliefsimError
from beliefsim.scenarios.values import Scenario
from beliefsim.viz._mpl import (
    BAND,
    ESTIMATE,
    MEASURE,
    SERIES,
    figure_bytes,
    fixed_figure,
    legend_outside,
    new_figure,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure


#: The figures of a Monte Carlo record, by kind (anis only where there are updates).
MC_KINDS = ("anees", "anis", "rmse")


def mc_figures(
    scenario: Scenario, a: dict[str, np.ndarray], verdict: dict[str, Any], fmt: str = "png"
) -> dict[str, bytes]:
    """{file name: bytes} of anees, anis and rmse figures."""
    out: dict[str, bytes] = {}
    for kind in MC_KINDS:
        if kind == "anis" and not len(a["anis"]):
            continue
        out[f"{kind}.{fmt}"] = figure_bytes(mc_figure(kind, scenario, a, verdict), fmt)
    if "anees_map" in a:  # SLAM
        out[f"anees-map.{fmt}"] = figure_bytes(map_figure(scenario, a), fmt)
    return out


def map_figure(scenario: Scenario, a: dict[str, np.ndarray]) -> Figure:
    """A SLAM batch: the whole state's ANEES (robot and placed landmarks) against its band
    and its mean dof, then the map's RMSE over every placed landmark of every run."""
    runs = len(a["seeds"])
    t = a["t"]
    fig = new_figure(9, 6.5)
    top, bottom = fig.subplots(2, 1, sharex=True)
    ok = np.isfinite(a["anees_map"])
    top.fill_between(t, a["anees_map_lo"], a["anees_map_hi"], color=BAND, alpha=0.25,
                     label="95% band (chi-square of the runs' summed dof)")  # fmt: skip
    top.plot(t[ok], a["anees_map"][ok], color=ESTIMATE, lw=1.0, label="ANEES of robot and map")
    top.plot(t, a["anees_map_dof"], color="k", lw=0.8, ls="--",
             label="its mean dof (3 + 2 per landmark placed)")  # fmt: skip
    title = f"{scenario.name} {scenario.filter.type}: robot and map over {runs} runs"
    top.set(ylabel="average NEES over runs", title=title)
    top.grid(alpha=0.3)
    legend_outside(top, "right")
    bottom.plot(t, a["map_rmse"], color=MEASURE, lw=1.0, label="map RMSE (placed landmarks)")
    bottom.set(xlabel="time t (s)", ylabel="map RMSE (m)")
    bottom.set_ylim(bottom=0)
    bottom.grid(alpha=0.3)
    legend_outside(bottom, "right")
    return fig


def mc_figure(
    kind: str, scenario: Scenario, a: dict[str, np.ndarray], verdict: dict[str, Any]
) -> Figure:
    """One figure of a Monte Carlo batch: "anees", "anis" or "rmse" (MC_KINDS)."""
    n = len(scenario.state_names)
    runs = len(a["seeds"])
    t = a["t"]
    if kind == "anees":
        fig = fixed_figure(9, 4.5)
        ax = fig.add_subplot()
        ok = np.isfinite(a["anees"])
        ax.fill_between(
            t,
            a["anees_lo"],
            a["anees_hi"],
            color=BAND,
            alpha=0.25,
            label=f"95% band of chi2({runs}·{n})/{runs}",
        )
        ax.plot(t[ok], a["anees"][ok], color=ESTIMATE, lw=1.0, label="ANEES per step")
        ax.axhline(n, color="k", lw=0.8, ls="--", label=f"n = {n}")
        inside = np.mean(
            (a["anees"][ok] >= a["anees_lo"][ok]) & (a["anees"][ok] <= a["anees_hi"][ok])
        )
        ax.set(
            xlabel="time t (s)",
            ylabel="average NEES over runs",
            title=f"{scenario.name} {scenario.filter.type}: ANEES over {runs} runs "
            f"({100 * inside:.1f}% of steps inside the band) — {verdict.get('verdict', '')}",
        )
        legend_outside(ax, "under", 3)
        ax.grid(alpha=0.3)
        return fig
    if kind == "anis":
        if not len(a["anis"]):
            raise BeliefsimError("plot anis: expected updates in the batch, got none")
        fig = fixed_figure(9, 4.5)
        ax = fig.add_subplot()
        tk, anis, lo, hi, n_runs = anis_by_time(a, scenario.dt)
        okn = np.isfinite(anis)
        m = int(a["nis_dof"][0])
        n_lo, n_hi = (int(n_runs[okn].min()), int(n_runs[okn].max())) if okn.any() else (0, 0)
        band = (
            f"95% band of chi2({n_hi}·{m})/{n_hi}"
            if n_lo == n_hi
            else f"95% band of chi2(N·{m})/N, N = measurements at that time, over runs and "
            f"landmarks ({n_lo} to {n_hi})"
        )
        ax.fill_between(tk, lo, hi, color=BAND, alpha=0.25, step="mid", label=band)
        ax.plot(tk[okn], anis[okn], "o-", ms=2.5, lw=0.8, color=MEASURE, label="ANIS per update")
        ax.axhline(m, color="k", lw=0.8, ls="--", label=f"m = {m}")
        ax.set(
            xlabel="time t (s)",
            ylabel="average NIS over runs",
            title=f"{scenario.name} {scenario.filter.type}: ANIS over {runs} runs",
        )
        legend_outside(ax, "under", 3)
        ax.grid(alpha=0.3)
        return fig
    if kind != "rmse":
        raise BeliefsimError(f"plot: expected one of {', '.join(MC_KINDS)}, got {kind!r}")
    fig = new_figure(9, 4.5)
    ax = fig.add_subplot()
    ax.plot(t, a["rmse_position"], color=ESTIMATE, lw=1.0, label="position (m)")
    ax.set(
        xlabel="time t (s)",
        ylabel="RMSE of position (m)",
        title=f"{scenario.name} {scenario.filter.type}: RMSE over {runs} runs",
    )
    ax.grid(alpha=0.3)
    if np.isfinite(a["rmse_heading"]).any():
        ax2 = ax.twinx()
        ax2.plot(t, a["rmse_heading"], color=MEASURE, lw=1.0, label="heading (rad)")
        ax2.set_ylabel("RMSE of heading (rad)")
        legend_outside(ax, "below", 2, ax2)
    else:
        legend_outside(ax)
    return fig


def anis_by_time(a: dict[str, np.ndarray], dt: float) -> tuple[np.ndarray, ...]:
    """The batch's ANIS at each update time, with its 95% band and the runs measured then.

    A map has one slot per (step, landmark): slots of one time are pooled (the NIS of every
    run that measured any of them, over their runs' count N), so that the band, chi2(N m)/N,
    is the pooled mean's own and does not jump between the landmarks of one report. Slots
    of sensors with different dof are not pooled (each keeps its own band)."""
    from beliefsim.metrics import chi2_band

    k, anis, n = a["update_k"], a["anis"], np.asarray(a.get("anis_runs", []), dtype=float)
    dof = a["nis_dof"]
    if len(n) != len(k) or len(np.unique(dof)) != 1 or len(np.unique(k)) == len(k):
        runs = n if len(n) == len(k) else np.full(len(k), np.nan)
        return k * dt, anis, a["anis_lo"], a["anis_hi"], runs
    keys = np.unique(k)
    at = np.searchsorted(keys, k)
    ok = np.isfinite(anis) & (n > 0)
    total, count = np.zeros(len(keys)), np.zeros(len(keys))
    np.add.at(total, at[ok], (anis * n)[ok])
    np.add.at(count, at[ok], n[ok])
    m = int(dof[0])
    lo, hi = np.full(len(keys), np.nan), np.full(len(keys), np.nan)
    for i, c in enumerate(count.tolist()):
        if c > 0:
            lo[i], hi[i] = chi2_band(m, int(c))
    with np.errstate(invalid="ignore", divide="ignore"):
        pooled = np.where(count > 0, total / np.where(count > 0, count, 1.0), np.nan)
    return keys * dt, pooled, lo, hi, count


#: What ``batches_figure`` draws: (the arrays' series, its band's, what it is, its dof)
TOGETHER = {
    "anees": ("anees", "anees_lo", "anees_hi", "ANEES of the robot"),
    "anees-map": ("anees_map", "anees_map_lo", "anees_map_hi", "ANEES of robot and map"),
}


def batches_figure(
    batches: list[tuple[str, Scenario, dict[str, np.ndarray], dict[str, Any]]], kind: str
) -> Figure:
    """Monte Carlo batches of one scenario side by side: each batch's ANEES over time
    ("anees": the robot's; "anees-map": robot and map, a SLAM batch's) on its own 95%
    band, in its own colour, log scale; the legend gives each verdict's statistic. The
    README's EKF-SLAM against first-estimates figure."""
    key, lo_key, hi_key, what = TOGETHER[kind]
    fig = new_figure(10, 5)
    ax = fig.add_subplot()
    for label, _, a, _ in batches:
        if key not in a:
            raise BeliefsimError(f"plot {kind}: expected a SLAM batch, got {label} without a map")
    a0 = batches[0][2]
    one_band = all(np.array_equal(a[lo_key], a0[lo_key], equal_nan=True)
                   and np.array_equal(a[hi_key], a0[hi_key], equal_nan=True)
                   for _, _, a, _ in batches)  # fmt: skip  # batches of as many runs
    if one_band:
        ax.fill_between(a0["t"], a0[lo_key], a0[hi_key], color=BAND, alpha=0.25, lw=0,
                        label="95% band")  # fmt: skip
    for i, (label, _, a, verdict) in enumerate(batches):
        colour = SERIES[i % len(SERIES)]
        t = a["t"]
        ok = np.isfinite(a[key])
        if not one_band:
            ax.fill_between(t, a[lo_key], a[hi_key], color=colour, alpha=0.12, lw=0,
                            label=f"95% band: {label}")  # fmt: skip
        said = (f" (time-averaged {verdict['value']:.2f}, {verdict['verdict']})"
                if verdict.get("value") is not None else "")  # fmt: skip
        ax.plot(t[ok], a[key][ok], color=colour, lw=1.0, label=f"{label}{said}")
    n = len(batches[0][1].state_names)
    if kind == "anees":
        ax.axhline(n, color="k", lw=0.8, ls="--", label=f"n = {n}")
    else:
        ax.plot(a0["t"], a0["anees_map_dof"], color="k", lw=0.8, ls="--",
                label="mean dof (3 + 2 per landmark placed)")  # fmt: skip
    sc = batches[0][1]
    runs = sorted({len(a["seeds"]) for _, _, a, _ in batches})
    title = f"{sc.name}: {what} over {', '.join(map(str, runs))} runs, batch by batch"
    ax.set(xlabel="time t (s)", ylabel="average NEES over runs", yscale="log", title=title)
    from matplotlib.ticker import FuncFormatter

    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(  # 2, 3, 5 of each decade: a log axis read as numbers
        FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "235" else "")
    )
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax, "right")
    return fig

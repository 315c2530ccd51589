"""The figures of one or several run records (matplotlib, object-oriented API).

The seed's three (measurement trajectory, predicted trajectory, covariance
trajectory) and: per-state errors with +-3 sigma bands, trace(P) and ellipse
area over time, NEES per step and NIS per update with their chi-square bands.
Several records (same truth, other filters or tunings) overlay, one colour each.
Every figure is a function of records only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.analysis.geometry import ellipse_points, measurement_points
from beliefsim.angles import wrap
from beliefsim.errors import RecordError
from beliefsim.gaussian import ellipse_area
from beliefsim.metrics import chi2_quantile
from beliefsim.record.model import PREDICT, UPDATE, RunRecord
from beliefsim.record.outputs import write_into
from beliefsim.viz._mpl import (
    FORMATS,
    MEASURE,
    PRIOR,
    SERIES,
    TRUTH,
    figure_bytes,
    legend_outside,
    new_figure,
    why_no_nees,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from beliefsim.scenarios.values import Scenario

Labelled = Sequence[tuple[str, RunRecord]]

UNITS = {"x": "m", "y": "m", "theta": "rad", "turn_bias": "rad/s"}


def label_of(record: RunRecord) -> str:
    """A legend label: the filter and its tuning when it is not the truth's."""
    f = record.scenario.filter
    parts = [f.type]
    if f.process_noise_scale != 1.0:
        parts.append(f"Q x{f.process_noise_scale:g}")
    if f.measurement_noise_scale != 1.0:
        parts.append(f"R x{f.measurement_noise_scale:g}")
    return " ".join(parts)


def labels_for(records: Sequence[tuple[RunRecord, str | Path]]) -> list[tuple[str, RunRecord]]:
    """(label, record) for records read from paths: label_of, and where two records would
    otherwise share a label, their scenarios' names when those differ (`--set name=...`
    says what a run is: "ekf (Plaza2-dead-reckoning)"), else their folders' names."""
    labels = [label_of(rec) for rec, _ in records]
    if len(set(labels)) < len(labels):
        names = [rec.scenario.name for rec, _ in records]
        tags = names if len(set(names)) == len(names) else [Path(p).name for _, p in records]
        labels = [f"{lab} ({tag})" for lab, tag in zip(labels, tags, strict=True)]
    return [(lab, rec) for lab, (rec, _) in zip(labels, records, strict=True)]


def _colour(i: int) -> str:
    return SERIES[i % len(SERIES)]


def _title(records: Labelled, what: str) -> str:
    """The figure's title; past TITLE_CHARS it wraps (a long scenario name was cut)."""
    import textwrap

    sc = records[0][1].scenario
    return textwrap.fill(f"{sc.name} (seed {sc.seed}): {what}", TITLE_CHARS)


#: a title longer than this wraps onto a second line
TITLE_CHARS = 78


def _world_axes(fig: Figure, records: Labelled) -> Axes:
    ax = fig.add_subplot()
    sc = records[0][1].scenario
    if sc.planar:
        ax.set_aspect("equal", adjustable="datalim")
        ax.set(xlabel="x (m)", ylabel="y (m)")
    else:  # a state without a position (a pendulum's angle and rate): by name
        ax.set(xlabel=sc.state_names[0], ylabel=sc.state_names[1])
    ax.grid(alpha=0.3)
    M = [p for spec in sc.sensors for p in spec.landmarks if not spec.estimate_landmarks]
    mapped = [s.landmarks for s in sc.sensors if s.estimate_landmarks and s.landmarks]
    if mapped:
        from beliefsim.viz.maps import draw_true_landmarks

        draw_true_landmarks(ax, np.array(mapped[0], dtype=np.float64))
    if M:
        P = np.array(M, dtype=np.float64)
        ax.plot(
            P[:, 0], P[:, 1], marker="*", ms=16 if len(M) < 20 else 10, color="gold",
            mec="k", ls="", label="landmark M" if len(M) == 1 else "landmarks", zorder=5,
        )  # fmt: skip
        if len(M) > 1:
            for i, p in enumerate(M):
                ax.annotate(
                    str(i), (p[0], p[1]), xytext=(6, 6), textcoords="offset points", fontsize=8
                )
    return ax


def _truth(ax: Axes, rec: RunRecord) -> None:
    ends = rec.step_end()
    if np.isfinite(rec.truth[ends, :2]).any():  # a data run without a truth draws none
        ax.plot(rec.truth[ends, 0], rec.truth[ends, 1], color=TRUTH, lw=1.6, label="ground truth")
    start = rec.truth[0, :2] if np.isfinite(rec.truth[0, :2]).all() else rec.mean[0, :2]
    ax.plot(*start, "o", color=TRUTH, ms=5, label="start")


def _landmark_label(sc: Scenario) -> str:
    kinds = {s.type for s in sc.sensors if s.is_landmark}
    if kinds == {"range_bearing"}:
        return "range/bearing: the landmark as measured from the estimate"
    return "landmark measurement: where it puts the landmark, seen from the estimate"


#: The most measurements the trajectory figure draws (evenly strided beyond that, said in
#: its legend): past a few hundred, rays and crosses hide the paths they explain.
MAX_MEASUREMENTS = 240


def _stride(n: int) -> int:
    return max(1, -(-n // MAX_MEASUREMENTS))


def _every(step: int, n: int) -> str:
    nth = {1: "st", 2: "nd", 3: "rd"}.get(step % 10 if step % 100 not in (11, 12, 13) else 0, "th")
    return "" if step == 1 else f" (every {step}{nth} of {n:,})"


def trajectory_figure(records: Labelled) -> Figure:
    """Truth, each estimate, and the positions the measurements imply (at most
    MAX_MEASUREMENTS of them, evenly strided, so that the paths stay visible)."""
    from matplotlib.collections import LineCollection

    fig = new_figure(8, 7)
    ax = _world_axes(fig, records)
    _truth(ax, records[0][1])
    rec0 = records[0][1]
    pts = measurement_points(rec0)
    lin = [m for m in pts if m.origin is None]
    rb = [m for m in pts if m.origin is not None]
    if lin:
        step = _stride(len(lin))
        P = np.array([m.point for m in lin[::step]])
        ax.plot(P[:, 0], P[:, 1], "x", color=MEASURE, ms=5, mew=1.2,
                label="measurement (the position it implies)" + _every(step, len(lin)))  # fmt: skip
    if rb:
        step = _stride(len(rb))
        shown = rb[::step]
        P = np.array([m.point for m in shown])
        ax.plot(P[:, 0], P[:, 1], "x", color=MEASURE, ms=4, mew=1.0,
                label=_landmark_label(rec0.scenario) + _every(step, len(rb)))  # fmt: skip
        rays = np.array([(m.origin, m.point) for m in shown], dtype=np.float64)  # (R, 2, 2)
        ax.add_collection(LineCollection(list(rays), colors=MEASURE, linewidths=0.4, alpha=0.35))
    for i, (label, rec) in enumerate(records):
        ends = rec.step_end()
        ax.plot(
            rec.mean[ends, 0],
            rec.mean[ends, 1],
            color=_colour(i),
            lw=1.2,
            label=f"estimate: {label}",
        )
        if rec.slam is not None:
            from beliefsim.viz.maps import draw_map

            draw_map(ax, rec, _colour(i), label, first=i == 0)
    if rec0.true_landmark is not None:
        from beliefsim.viz.maps import draw_associations

        draw_associations(ax, rec0)
    ax.set_title(_title(records, "trajectory and measurements" if pts else "trajectory"))
    legend_outside(ax, "below", ncol=2)
    return fig


def prior_figure(records: Labelled) -> Figure:
    """The predicted (prior) trajectory: means after each predict, jumps at updates."""
    fig = new_figure(8, 7)
    ax = _world_axes(fig, records)
    _truth(ax, records[0][1])
    for i, (label, rec) in enumerate(records):
        pr = np.flatnonzero(rec.event == PREDICT)
        ax.plot(
            rec.mean[pr, 0],
            rec.mean[pr, 1],
            ".",
            ms=2.5,
            color=_colour(i),
            label=f"prior mean after each predict: {label}",
        )
        for e in np.flatnonzero(rec.event == UPDATE).tolist():
            ax.annotate(
                "",
                xy=(float(rec.mean[e, 0]), float(rec.mean[e, 1])),
                xytext=(float(rec.mean[e - 1, 0]), float(rec.mean[e - 1, 1])),
                arrowprops={"arrowstyle": "->", "color": _colour(i), "lw": 0.8},
            )
    ax.set_title(_title(records, "predicted trajectory (arrows: the jump at each update)"))
    legend_outside(ax, "below", ncol=2)
    return fig


#: The most updates whose ellipse pairs the covariance figure draws (evenly strided
#: beyond that, said in its title): a hundred overlapping pairs read as a smear.
MAX_ELLIPSES = 16


def covariance_figure(records: Labelled, confidence: float = 0.95, scale: float = 1.0) -> Figure:
    """95% position ellipses along the path: before (prior) and after an update, at most
    MAX_ELLIPSES updates of each record, evenly strided (the title says which)."""
    fig = new_figure(8, 7)
    ax = _world_axes(fig, records)
    _truth(ax, records[0][1])
    step, total = 1, 0
    for i, (label, rec) in enumerate(records):
        ends = rec.step_end()
        ax.plot(rec.mean[ends, 0], rec.mean[ends, 1], color=_colour(i), lw=0.8, alpha=0.6,
                label=f"{label}: estimate")  # fmt: skip
        ups = np.flatnonzero(rec.event == UPDATE)
        total = max(total, len(ups))
        step = max(step, -(-len(ups) // MAX_ELLIPSES))
    for i, (label, rec) in enumerate(records):
        first = True
        for e in np.flatnonzero(rec.event == UPDATE)[::step].tolist():
            # one record: the prior in the prior's colour; several: each in its own
            # colour, dashed before the update (two orange sets could not be told apart)
            before = PRIOR if len(records) == 1 else _colour(i)
            for row, style, col in ((e - 1, "--", before), (e, "-", _colour(i))):
                pts = ellipse_points(rec.mean[row, :2], rec.cov[row, :2, :2], confidence, scale)
                ax.plot(
                    pts[:, 0],
                    pts[:, 1],
                    style,
                    color=col,
                    lw=0.8,
                    label=(f"{label}: before update" if style == "--" else f"{label}: after update")
                    if first
                    else None,
                )
            first = False
    which = "every update" if step == 1 else f"every {step}th update of {total}"
    what = f"{100 * confidence:g}% covariance ellipses at {which}"
    if scale != 1.0:
        what += f" (axes exaggerated x{scale:g})"
    ax.set_title(_title(records, what))
    legend_outside(ax, "below", ncol=2)
    return fig


def _unit(name: str) -> str:
    """' (m)', ' (rad)' or '' (a state of unknown unit: no empty brackets)."""
    if name.startswith("bias_"):  # a range sensor's bias (models/sensors.RangeOnly)
        return " (m)"
    if name.startswith("scale_"):  # its scale: a fraction of the range
        return " (fraction)"
    return f" ({UNITS[name]})" if name in UNITS else ""


def _fit_bands(ax: Any, spans: list[tuple[str, float, float, float]]) -> None:
    """Keep a panel's y axis on what can be read: where one record's band is over 5 times
    the narrowest's (dead reckoning beside a filter), the axis spans every error and the
    other bands, and the panel names the bands that leave it."""
    if len(spans) < 2:
        return
    narrow = min(med for _, _, med, _ in spans)
    wide = [lab for lab, _, med, _ in spans if med > 5 * max(narrow, 1e-300)]
    if not wide:
        return
    kept = [top for lab, _, _, top in spans if lab not in wide]
    lim = 1.15 * max([e for _, e, _, _ in spans] + kept)
    if not (math.isfinite(lim) and lim > 0):
        return
    ax.set_ylim(-lim, lim)
    ax.text(0.99, 0.95, f"±3σ beyond the axis: {', '.join(wide)}", transform=ax.transAxes,
            ha="right", va="top", fontsize=8)  # fmt: skip


def errors_figure(records: Labelled) -> Figure:
    """Per-state error truth - estimate with the +-3 sigma band from the recorded P (one
    legend, on the first panel; a state the truth lacks shows its band only, and says so)."""
    names = records[0][1].state_names
    angular = records[0][1].scenario.filter_motion().angular
    fig = new_figure(9, 2.4 * len(names) + 0.6)
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    known = np.zeros(len(names), dtype=bool)
    #: per state, each record's (label, largest |error|, median and largest band)
    spans: list[list[tuple[str, float, float, float]]] = [[] for _ in names]
    for i, (label, rec) in enumerate(records):
        ends = rec.step_end()
        t = rec.t[ends]
        for s in range(len(names)):
            err = rec.truth[ends, s] - rec.mean[ends, s]
            band = 3 * np.sqrt(np.clip(rec.cov[ends, s, s], 0.0, None))
            if s < len(angular) and angular[s]:
                err = wrap(err)
                band = np.minimum(band, math.pi)  # an angle's error is within ±pi
            known[s] |= bool(np.isfinite(err).any())
            ax = axes[s]
            seen = bool(np.isfinite(err).any())  # no truth for it: no line, no legend entry
            ax.plot(t, err, color=_colour(i), lw=0.9, label=f"error: {label}" if seen else None)
            ax.fill_between(t, -band, band, color=_colour(i), alpha=0.15,
                            label=f"±3σ from P: {label}")  # fmt: skip
            fin = np.isfinite(err)
            spans[s].append((label, float(np.abs(err[fin]).max()) if fin.any() else 0.0,
                             float(np.nanmedian(band)), float(np.nanmax(band))))  # fmt: skip
    for s in range(len(names)):
        _fit_bands(axes[s], spans[s])
    for s, name in enumerate(names):
        axes[s].set_ylabel(f"{name} error{_unit(name)}")
        axes[s].axhline(0.0, color="k", lw=0.5)
        axes[s].grid(alpha=0.3)
        if not known[s]:
            axes[s].text(0.01, 0.95, f"no truth for {name}: its ±3σ band only",
                         transform=axes[s].transAxes, va="top", fontsize=8)  # fmt: skip
    legend_outside(axes[0])
    axes[-1].set_xlabel("time t (s)")
    what = "estimation error and its ±3σ band" if known.any() else "±3σ bands only (no truth)"
    wrapped = " (angles wrapped, their bands at most ±π)" if any(angular) and known.any() else ""
    axes[0].set_title(_title(records, what + wrapped))
    return fig


def uncertainty_figure(records: Labelled, confidence: float = 0.95) -> Figure:
    """trace(P) and the 95% position-ellipse area at every event: the sawtooth."""
    from beliefsim.metrics import ellipse_scale

    c = ellipse_scale(confidence, 2)
    fig = new_figure(9, 6)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i, (label, rec) in enumerate(records):
        t = rec.t
        tr = np.trace(rec.cov, axis1=1, axis2=2)
        area = np.array([ellipse_area(P[:2, :2], c) for P in rec.cov])
        ax1.plot(t, tr, color=_colour(i), lw=0.9, label=label)
        ax2.plot(t, area, color=_colour(i), lw=0.9, label=label)
        up = rec.event == UPDATE
        ax1.plot(t[up], tr[up], "v", ms=3, color=_colour(i))
        ax2.plot(t[up], area[up], "v", ms=3, color=_colour(i))
    names = records[0][1].state_names
    units = {_unit(n).strip(" ()") for n in names}
    unit = " (m²)" if units == {"m"} else " (mixed units)"  # a sum over states of m², rad²...
    ax1.set(
        ylabel=f"trace(P){unit}",
        title=_title(records, "uncertainty: grows at each predict, drops at each update (▼)"),
    )
    sc = records[0][1].scenario
    of = "(m²)" if sc.planar else f"of ({', '.join(sc.state_names[:2])})"
    ax2.set(ylabel=f"{100 * confidence:g}% ellipse area {of}", xlabel="time t (s)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        legend_outside(ax)
        _log_when_apart(ax)
    return fig


def _log_when_apart(ax: Any) -> None:
    """A log y axis where the records' largest values lie over 20 times apart (dead
    reckoning's uncertainty beside a filter's: on a linear axis the filter's would be a
    flat line in the bottom twentieth). One record keeps its linear axis."""
    tops = []
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        y = y[np.isfinite(y) & (y > 0)]
        if y.size:
            tops.append(float(y.max()))
    if len(tops) > 1 and max(tops) > 20 * min(tops):
        ax.set_yscale("log")


def consistency_figure(records: Labelled, confidence: float = 0.95) -> Figure:
    """NEES per step and NIS per update of each run, with the two-sided chi-square band;
    the NIS alone, saying why, where no record has a truth to score its state against."""
    q = (1.0 - confidence) / 2.0
    n = len(records[0][1].state_names)
    lo, hi = chi2_quantile(q, n), chi2_quantile(1 - q, n)
    scored = any(np.isfinite(rec.nees).any() for _, rec in records)
    if scored:
        fig = new_figure(9, 6)
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        ax1.axhspan(
            lo, hi, color="#2ca02c", alpha=0.15, label=f"{100 * confidence:g}% band of chi2({n})"
        )
    else:
        fig = new_figure(9, 4)
        ax2 = fig.add_subplot()
    ms: set[int] = set()
    inside: list[float] = []  # each run's steps in the band, in its legend label
    low = math.inf  # the smallest positive NEES drawn
    for i, (label, rec) in enumerate(records):
        ends = rec.step_end()
        ok = np.isfinite(rec.nees[ends])
        v = rec.nees[ends][ok]
        if scored:
            if ok.any():
                inside.append(100.0 * float(np.mean((v >= lo) & (v <= hi))))
                low = min(low, float(v[v > 0].min())) if (v > 0).any() else low
            ax1.plot(
                rec.t[ends][ok],
                v,
                color=_colour(i),
                lw=0.6,
                label=f"NEES: {label} (mean {np.mean(v):.2f}, {inside[-1]:.0f}% of steps in "
                "the band)"
                if ok.any()
                else f"NEES: {label} (none: no full truth)",
            )
        up = np.flatnonzero((rec.event == UPDATE) & np.isfinite(rec.nis))
        if not len(up):
            continue  # a run without updates (dead reckoning) has no NIS to show
        ax2.plot(
            rec.t[up],
            rec.nis[up],
            "o-",
            ms=2.5,
            lw=0.6,
            color=_colour(i),
            label=f"NIS: {label} (mean {np.mean(rec.nis[up]):.2f})",
        )
        for j in set(rec.sensor[up].tolist()):
            ms.add(len(rec.scenario.sensors[j].measurement_names))
    for m in sorted(ms):
        ax2.axhspan(
            chi2_quantile(q, m),
            chi2_quantile(1 - q, m),
            color="#2ca02c",
            alpha=0.15,
            label=f"{100 * confidence:g}% band of chi2({m})",
        )
        ax2.axhline(m, color="k", lw=0.6, ls="--")  # its mean: a consistent NIS averages m
    ax2.set(ylabel="NIS", xlabel="time t (s)")
    if not scored:
        what = f"consistency of one run: NIS per update (no NEES: {why_no_nees(records[0][1])})"
        fig.suptitle(_title(records, what))  # the figure's: a wide legend cannot push it out
        ax2.grid(alpha=0.3)
        legend_outside(ax2)
        return fig
    ax1.axhline(n, color="k", lw=0.6, ls="--")
    what = "consistency of one run: NEES per step, NIS per update"
    ax1.set(ylabel="NEES")
    fig.suptitle(_title(records, what))  # the figure's: a wide legend cannot push it out
    ax1.set_yscale("log")
    if math.isfinite(low) and low < lo / 1000:
        # a start at the truth (NEES ~ 0) would stretch the axis over many decades
        # below the band: keep three (a NEES below them is off the axis)
        ax1.set_ylim(bottom=lo / 1000)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        legend_outside(ax)
    return fig


FIGURES = {
    "trajectory": trajectory_figure,
    "prior": prior_figure,
    "covariance": covariance_figure,
    "errors": errors_figure,
    "uncertainty": uncertainty_figure,
    "consistency": consistency_figure,
}


def figures_for(records: Labelled) -> dict[str, Callable[[Labelled], Figure]]:
    """FIGURES, and "map" (viz/maps.py) where a record estimated its map (SLAM)."""
    figures: dict[str, Callable[[Labelled], Figure]] = dict(FIGURES)
    if any(rec.slam is not None for _, rec in records):
        from beliefsim.viz.maps import map_figure

        figures["map"] = map_figure
    return figures


def same_truth(records: Labelled) -> None:
    """RecordError unless every record has the truth of the first (one seed, one scenario)."""
    base = records[0][1]
    for label, rec in records[1:]:
        if rec.truth.shape != base.truth.shape or not np.array_equal(
            rec.truth[rec.step_end()], base.truth[base.step_end()], equal_nan=True
        ):
            raise RecordError(
                f"{label}: expected the same truth as {records[0][0]} (same scenario and seed), "
                "got a different one"
            )


def render_all(
    records: Labelled,
    fmt: str = "png",
    scale: float = 1.0,
    on_figure: Callable[[int], None] | None = None,
) -> dict[str, bytes]:
    """{file name: bytes} of every figure; ``on_figure(1)`` after each (progress)."""
    if fmt not in FORMATS:
        raise RecordError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    same_truth(records)
    out = {}
    for name, make in figures_for(records).items():
        fig = covariance_figure(records, scale=scale) if name == "covariance" else make(records)
        out[f"{name}.{fmt}"] = figure_bytes(fig, fmt)
        if on_figure is not None:
            on_figure(1)
    return out


def write_figures(files: dict[str, bytes], out_dir: Path | str) -> list[Path]:
    """Write each file atomically into ``out_dir``; refuse (before writing any) to
    overwrite a file beliefsim did not write (record/outputs.py)."""
    return write_into(files, out_dir)

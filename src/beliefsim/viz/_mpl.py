"""matplotlib set-up shared by the figures: the Agg backend, a house style, PNG/SVG/PDF bytes."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from beliefsim.record.model import RunRecord

FORMATS = ("png", "svg", "pdf")

#: Colours of the layers, the same in figures and the animation.
TRUTH = "#222222"
ESTIMATE = "#1f77b4"
MEASURE = "#d62728"
PRIOR = "#ff7f0e"
BAND = "#2ca02c"
#: One colour per estimate, none of them a layer's (the measurements' red, the prior's
#: orange, the bands' green, the truth's black), the same in the figures and the window.
SERIES = ("#1f77b4", "#9467bd", "#17becf", "#8c564b", "#e377c2", "#bcbd22")


def rgb(hex_colour: str) -> tuple[int, int, int]:
    """'#rrggbb' as an (r, g, b) tuple of 0-255 ints."""
    h = hex_colour.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


#: a legend under a figure keeps its columns while they fit this many characters a row
BELOW_CHARS = 90


def legend_outside(ax: Axes, where: str = "right", ncol: int = 1, *more: Axes) -> None:
    """The legend of ``ax`` (and of ``more`` axes sharing it) beside ("right") the axes,
    under the whole figure ("below"), or under a ``fixed_figure``'s axes ("under"), never
    on the data.

    The figures use constrained layout, which makes room for either.
    """
    handles, labels = ax.get_legend_handles_labels()
    for other in more:
        h, lab = other.get_legend_handles_labels()
        handles, labels = handles + h, labels + lab
    if where == "right":
        ax.legend(
            handles,
            labels,
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            borderaxespad=0.0,
            fontsize=8,
        )
    elif where == "under":  # a fixed_figure's: one row under the axes' x label
        ax.legend(
            handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=ncol,
            fontsize=8, frameon=False,
        )  # fmt: skip
    else:
        fig = ax.get_figure()
        assert fig is not None
        if ncol > 1 and ncol * max((len(t) for t in labels), default=0) > BELOW_CHARS:
            ncol = 1  # long labels (a SLAM map's) in one column: none cut at the edge
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8)


def new_figure(width: float = 8.0, height: float = 5.0, **kw: Any) -> Figure:
    """A Figure not attached to pyplot (no global state, no window), constrained layout."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained", **kw)
    return fig


def fixed_figure(width: float, height: float, right: float = 0.97, bottom: float = 0.21) -> Figure:
    """A one-axes Figure with fixed margins and room below the axes for a one-row legend
    (``legend_outside(ax, "under", ncol)``): what a constrained layout would find for
    these figures, without its cost (a third of the drawing time of a Monte Carlo
    record's figures); the axes keep the figure's whole width."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    fig.subplots_adjust(left=0.08, right=right, bottom=bottom, top=0.9)
    return fig


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """The figure rendered as ``fmt`` (png, svg, pdf), without dates in the metadata.

    The metadata carry beliefsim's mark (record/outputs.py), so a later command may
    replace the file and no other.
    """
    from beliefsim.record.outputs import MARK_TEXT

    if fmt not in FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    buf = io.BytesIO()
    metadata: dict[str, Any] = {"Software": MARK_TEXT}
    if fmt == "svg":
        metadata = {"Date": None, "Creator": MARK_TEXT}
    elif fmt == "pdf":
        metadata = {"CreationDate": None, "ModDate": None, "Creator": MARK_TEXT}
    fig.savefig(buf, format=fmt, metadata=metadata)
    return buf.getvalue()


def why_no_nees(rec: RunRecord) -> str:
    """Why a record has no NEES to show: the states its truth lacks (a data run's truth
    holds the pose, not the biases it estimates), or no truth at all."""
    seen = np.atleast_1d(np.isfinite(np.asarray(rec.truth, dtype=np.float64)).any(axis=0))
    finite = [bool(v) for v in seen]
    missing = [s for s, ok in zip(rec.state_names, finite, strict=True) if not ok]
    return f"the truth has no {', '.join(missing)}" if missing and any(finite) else "no truth"

"""matplotlib set-up shared by the figures: the Agg backend, a house style, PNG/SVG/PDF bytes."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FORMATS = ("png", "svg", "pdf")

#: Colours of the layers, the same in figures and the animation.
TRUTH = "#222222"
ESTIMATE = "#1f77b4"
MEASURE = "#d62728"
PRIOR = "#ff7f0e"
BAND = "#2ca02c"
SERIES = ("#1f77b4", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")


def new_figure(width: float = 8.0, height: float = 5.0, **kw: Any) -> Figure:
    """A Figure not attached to pyplot (no global state, no window)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained", **kw)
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

"""What the API returns: a run's record with its views, a Monte Carlo batch, a
comparison, a sweep; each shows itself in a notebook (``_repr_html_``)."""

from __future__ import annotations

import base64
import html
import math
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.errors import BeliefsimError
from beliefsim.record import model as _model
from beliefsim.record.mc import MonteCarloResult
from beliefsim.scenarios.values import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The one-run figures, as ``beliefsim plot`` writes them (``RunRecord.plot(kind)``).
RUN_FIGURES = ("trajectory", "prior", "covariance", "errors", "uncertainty", "consistency")
#: The Monte Carlo figures (``MonteCarlo.plot(kind)``).
MC_FIGURES = ("anees", "anis", "rmse")


#: One run's record (record/model.py); the API gives it its views below.
RunRecord = _model.RunRecord


def _plot(
    rec: RunRecord, kind: str = "trajectory", *others: RunRecord, labels: Sequence[str] = ()
) -> Figure:
    """``RunRecord.plot``: a figure of ``beliefsim plot``, one of RUN_FIGURES, this record
    (and ``others`` over the same truth) drawn together."""
    from beliefsim.viz import plots

    recs = [rec, *others]
    names = list(labels) or [plots.label_of(r) for r in recs]
    labelled = list(zip(names, recs, strict=True))
    figures = plots.figures_for(labelled)
    if kind not in figures:
        raise BeliefsimError(f"plot: expected one of {', '.join(figures)}, got {kind!r}")
    plots.same_truth(labelled)
    return _shown_inline(figures[kind](labelled))


def _animate(
rec: RunRecord, fps: float = 10.0, speed: float | None = None,
size: tuple[int, int] = (800, 600),
) -> Animation:  # fmt: skip
    """The animation as a GIF a notebook shows inline (needs pygame: the viz extra)."""
    return _animation([(rec.scenario.filter.type, rec)], fps, speed, size)


def _html(rec: RunRecord) -> str:
    s = rec.summary
    rows = [
        ("scenario", s["scenario"]), ("filter", s["filter"]), ("seed", s["seed"]),
        ("steps", s["steps"]), ("updates applied", f"{s['updates_applied']}/{s['updates']}"),
        ("RMSE position (m)", s["rmse_position_m"]),
        ("RMSE heading (rad)", s["rmse_heading_rad"]),
        ("mean NEES", s["mean_nees"]), ("mean NIS", s["mean_nis"]),
    ]  # fmt: skip
    return _table(rows) + _figure_html(rec.plot("trajectory"))


_model.VIEWS.update(plot=_plot, animate=_animate, html=_html)


class Animation:
    """A GIF of the animation: ``_repr_html_`` shows it inline; ``data`` its bytes."""

    def __init__(self, data: bytes) -> None:
        self.data = data

    def save(self, path: str | Path) -> Path:
        """Write the GIF to ``path`` (never over a file beliefsim did not write)."""
        from beliefsim.record.outputs import write_file

        return write_file(Path(path), self.data)

    def _repr_html_(self) -> str:
        b64 = base64.b64encode(self.data).decode("ascii")
        return f'<img src="data:image/gif;base64,{b64}" alt="beliefsim animation"/>'


def _animation(
    records: list[tuple[str, _model.RunRecord]], fps: float, speed: float | None,
    size: tuple[int, int],
) -> Animation:  # fmt: skip
    from beliefsim.viz.export import export
    from beliefsim.viz.scene import Scene

    scene = Scene(records, size=size, interactive=False)
    with tempfile.TemporaryDirectory() as tmp:
        path = export(scene, Path(tmp) / "animation.gif", fps=fps, speed=speed, quiet=True)
        return Animation(path.read_bytes())


def _shown_inline(fig: Figure) -> Figure:
    """``fig``, with IPython (when it is running) told to show figures as PNG: ours are
    made without pyplot, which is what would otherwise register that."""
    import sys

    if "IPython" in sys.modules:
        from IPython import get_ipython

        ip = get_ipython()
        if ip is not None:
            from matplotlib.figure import Figure as _Figure

            from beliefsim.viz._mpl import figure_bytes

            png = ip.display_formatter.formatters["image/png"]
            png.for_type(_Figure, lambda f: figure_bytes(f, "png"))
    return fig


def _figure_html(fig: Figure) -> str:
    from beliefsim.viz._mpl import figure_bytes

    b64 = base64.b64encode(figure_bytes(fig, "png")).decode("ascii")
    return f'<img src="data:image/png;base64,{b64}" style="max-width:640px"/>'


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "—" if not math.isfinite(v) else f"{v:.4g}"
    return "—" if v is None else html.escape(str(v))


def _table(rows: Iterable[tuple[str, Any]]) -> str:
    body = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th><td>{_cell(v)}</td></tr>"
                   for k, v in rows)  # fmt: skip
    return f"<table>{body}</table>"


@dataclass(frozen=True, eq=False)
class MonteCarlo:
    """The statistics of a batch of runs: ``summary`` (summary.json, the verdict
    included), ``arrays`` (results.npz), ``plot(kind)``, ``save(dir)``."""

    result: MonteCarloResult

    @property
    def summary(self) -> dict[str, Any]:
        return self.result.summary()

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        return self.result.arrays

    @property
    def verdict(self) -> dict[str, Any]:
        return self.result.verdict

    @property
    def scenario(self) -> Scenario:
        return self.result.scenario

    def plot(
        self, kind: str = "anees", *others: MonteCarlo, labels: Sequence[str] | None = None
    ) -> Figure:
        """One of MC_FIGURES: ANEES with its band, ANIS, RMSE over time; a SLAM batch's
        "anees-map" too (robot and map). With ``others`` (batches on the same time axis),
        "anees" or "anees-map" of each batch side by side, labelled by ``labels`` (default:
        each batch's filter and Jacobians)."""
        from beliefsim.viz.mc_figures import batches_figure, map_figure, mc_figure

        r = self.result
        if others:
            every = [self, *others]
            names = list(labels) if labels is not None else [
                f"{m.scenario.filter.type} ({m.scenario.filter.jacobians})" for m in every
            ]  # fmt: skip
            if len(names) != len(every):
                raise BeliefsimError(f"labels: expected {len(every)}, got {len(names)}")
            pairs = zip(names, every, strict=True)
            batches = [(n, m.scenario, m.arrays, m.verdict) for n, m in pairs]
            return _shown_inline(batches_figure(batches, kind))
        if kind == "anees-map" and "anees_map" in r.arrays:
            return _shown_inline(map_figure(r.scenario, r.arrays))
        return _shown_inline(mc_figure(kind, r.scenario, r.arrays, r.verdict))

    def save(self, out: str | Path) -> Path:
        """Write the Monte Carlo record: the same bytes as ``beliefsim mc --out``."""
        from beliefsim.record.mc import write_mc
        from beliefsim.viz.mc_figures import mc_figures

        r = self.result
        return write_mc(r, out, mc_figures(r.scenario, r.arrays, r.verdict))

    def _repr_html_(self) -> str:
        s = self.summary
        v = s["verdict"]
        rows = [
            ("scenario", s["scenario"]), ("filter", s["filter"]), ("runs", s["runs"]),
            ("seed", s["seed"]), ("engine", s["engine"]), ("verdict", v.get("verdict")),
            ("time-averaged NEES", v.get("value")), ("95% interval", v.get("ci95")),
            ("mean ANIS", s["mean_anis"]), ("RMSE position (m)", s["rmse_position_m"]),
        ]  # fmt: skip
        return _table(rows) + _figure_html(self.plot("anees"))


@dataclass(frozen=True, eq=False)
class Comparison:
    """Filters over one truth: ``records`` by filter name, and ``table`` (one dict per
    filter: RMSE, mean NEES and NIS, microseconds per step)."""

    records: dict[str, RunRecord]
    table: list[dict[str, Any]]

    def plot(self, kind: str = "trajectory") -> Figure:
        recs = list(self.records.values())
        return recs[0].plot(kind, *recs[1:], labels=list(self.records))

    def _repr_html_(self) -> str:
        keys = ["filter", "rmse_position_m", "rmse_heading_rad", "mean_nees", "mean_nis",
                "us_per_step"]  # fmt: skip
        head = "".join(f"<th>{k}</th>" for k in keys)
        body = "".join("<tr>" + "".join(f"<td>{_cell(r[k])}</td>" for k in keys) + "</tr>"
                       for r in self.table)  # fmt: skip
        return f"<table><tr>{head}</tr>{body}</table>" + _figure_html(self.plot())


@dataclass(frozen=True, eq=False)
class Sweep:
    """A grid of Monte Carlo batches: ``summary`` (summary.json: the grid, a row per
    cell), ``rows``, ``cell(i)`` (cell i's Monte Carlo record, read back)."""

    out: Path
    summary: dict[str, Any]

    @property
    def rows(self) -> list[dict[str, Any]]:
        return list(self.summary["rows"])

    def cell(self, i: int) -> MonteCarlo:
        from beliefsim.sweeps import CELLS

        name = f"{i:03d}-{self.summary['rows'][i]['filter']}"
        from beliefsim.api import load_record

        got = load_record(self.out / CELLS / name)
        assert isinstance(got, MonteCarlo)
        return got

    def _repr_html_(self) -> str:
        keys = [g["key"] for g in self.summary["grid"]]
        cols = [*keys, "filter", "anees", "anees_lo", "anees_hi", "verdict", "rmse_position_m"]
        head = "".join(f"<th>{html.escape(k)}</th>" for k in cols)
        body = "".join("<tr>" + "".join(f"<td>{_cell(r[k])}</td>" for k in cols) + "</tr>"
                       for r in self.rows)  # fmt: skip
        figure = self.out / "anees.png"
        img = ""
        if figure.is_file():
            b64 = base64.b64encode(figure.read_bytes()).decode("ascii")
            img = f'<img src="data:image/png;base64,{b64}" style="max-width:720px"/>'
        return f"<table><tr>{head}</tr>{body}</table>" + img

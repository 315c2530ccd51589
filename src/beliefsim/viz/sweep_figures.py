"""The figures of a sweep: time-averaged NEES over the grid, one panel per filter.

Two keys: a heatmap, each cell coloured by its verdict (consistent, overconfident,
pessimistic, failed) with its value written in it. One key: the value with its 95%
interval against the setting, the cells whose interval holds n shaded as the
consistent band. RMSE beside it the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from beliefsim.viz._mpl import ESTIMATE, MEASURE, figure_bytes, fixed_figure

VERDICT_COLOURS = {
    "consistent": "#59a14f",
    "overconfident": "#e15759",
    "pessimistic": "#4e79a7",
    "undetermined": "#bab0ac",
    "failed": "#333333",
}


def _text(v: Any) -> str:
    from beliefsim.scenarios.toml_out import _value

    return _value(v)


def sweep_figures(
    grid: list[tuple[str, list[Any]]], filters: list[str], rows: list[dict[str, Any]], name: str
) -> dict[str, bytes]:
    """{file name: PNG bytes}: anees.png and rmse.png for one or two keys (none beyond)."""
    if len(grid) > 2:
        return {}
    out = {}
    for metric, fname in (("anees", "anees.png"), ("rmse_position_m", "rmse.png")):
        out[fname] = figure_bytes(_figure(grid, filters, rows, name, metric), "png")
    return out


def _figure(
    grid: list[tuple[str, list[Any]]], filters: list[str], rows: list[dict[str, Any]],
    name: str, metric: str,
) -> Any:  # fmt: skip
    nf = len(filters)
    fig = fixed_figure(4.6 * nf + 1.2, 4.4, right=0.7, bottom=0.12)
    what = "time-averaged NEES" if metric == "anees" else "RMSE of position (m)"
    for i, f in enumerate(filters):
        ax = fig.add_subplot(1, nf, i + 1)
        mine = [r for r in rows if r["filter"] == f]
        if len(grid) == 2:
            _heatmap(ax, grid, mine, metric)
        else:
            _lines(ax, grid, mine, metric)
        ax.set_title(f"{name}: {f}", fontsize=10)
    fig.suptitle(f"{what} over the grid" + (" (colour: verdict)" if len(grid) == 2 else ""),
                 fontsize=11)  # fmt: skip
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.2, top=0.82, wspace=0.35)
    return fig


def _heatmap(
    ax: Any, grid: list[tuple[str, list[Any]]], rows: list[dict[str, Any]], metric: str
) -> None:
    from matplotlib.patches import Patch, Rectangle

    (k1, v1), (k2, v2) = grid
    for r in rows:
        i, j = v1.index(r[k1]), v2.index(r[k2])
        colour = VERDICT_COLOURS.get(str(r["verdict"]), "#bab0ac")
        if metric != "anees":
            colour = "#f2f2f2"
        ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, color=colour, alpha=0.85))
        val = r[metric]
        ax.text(i, j, "—" if val is None else f"{val:.3g}", ha="center", va="center", fontsize=9,
                color="white" if metric == "anees" else "black")  # fmt: skip
    ax.set_xlim(-0.5, len(v1) - 0.5)
    ax.set_ylim(-0.5, len(v2) - 0.5)
    ax.set_xticks(range(len(v1)), [_text(v) for v in v1], fontsize=8)
    ax.set_yticks(range(len(v2)), [_text(v) for v in v2], fontsize=8)
    ax.set_xlabel(k1, fontsize=9)
    ax.set_ylabel(k2, fontsize=9)
    if metric == "anees":
        seen = sorted({str(r["verdict"]) for r in rows})
        handles = [Patch(color=VERDICT_COLOURS.get(v, "#bab0ac"), label=v) for v in seen]
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3,
                  fontsize=8, frameon=False)  # fmt: skip


def _lines(
    ax: Any, grid: list[tuple[str, list[Any]]], rows: list[dict[str, Any]], metric: str
) -> None:
    ((key, vals),) = grid
    x = np.arange(len(vals))
    y = np.array([np.nan if r[metric] is None else r[metric] for r in rows], dtype=float)
    if metric == "anees":
        lo = np.array(
            [np.nan if r["anees_lo"] is None else r["anees_lo"] for r in rows], dtype=float
        )
        hi = np.array(
            [np.nan if r["anees_hi"] is None else r["anees_hi"] for r in rows], dtype=float
        )
        for xi, r in zip(x, rows, strict=True):
            if r["verdict"] == "consistent":
                ax.axvspan(
                    xi - 0.5, xi + 0.5, color=VERDICT_COLOURS["consistent"], alpha=0.18, lw=0
                )
        ax.errorbar(x, y, yerr=[y - lo, hi - y], fmt="o-", color=ESTIMATE, capsize=3,
                    label="ANEES, 95% interval")  # fmt: skip
        n = next((r["n"] for r in rows if r.get("n")), None)
        if n:
            ax.axhline(n, color="k", lw=0.8, ls="--", label=f"n = {n}")
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3,
                  frameon=False)  # fmt: skip
    else:
        ax.plot(x, y, "o-", color=MEASURE, label="RMSE position")
    ax.set_xticks(x, [_text(v) for v in vals], fontsize=8)
    ax.set_xlabel(key, fontsize=9)
    ax.grid(alpha=0.3)

"""The report of a sweep record: its grid, a row per cell, what is consistent, figures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from beliefsim.errors import RecordError
from beliefsim.reporting.document import Cell, Section, Table


def is_sweep(p: Path) -> bool:
    try:
        return bool(json.loads((p / "summary.json").read_text("utf-8")).get("kind") == "sweep")
    except (OSError, ValueError, AttributeError):
        return False


def build_sweep(p: Path) -> tuple[str, list[Section]]:
    from beliefsim.viz.sweep_figures import sweep_figures

    s: dict[str, Any] = json.loads((p / "summary.json").read_text("utf-8"))
    if s.get("status") == "running" or "rows" not in s:
        raise RecordError(f"{p}: a sweep that has not finished (run it again with --resume)")
    grid = [(g["key"], list(g["values"])) for g in s["grid"]]
    keys = [k for k, _ in grid]
    title = (
        f"beliefsim sweep report: {s['scenario']}, {s['cells']} cells of {s['runs']} runs "
        f"from seed {s['seed']}"
    )
    gt = Table("grid", "The grid", ["key", "values"])
    for k, vals in grid:
        gt.rows.append([k, ", ".join(map(str, vals))])
    gt.rows.append(["filters", ", ".join(s["filters"])])
    header = [*keys, "filter", "ANEES", "95% lower", "95% upper", "ANIS", "RMSE position (m)",
              "verdict"]  # fmt: skip
    ct = Table("cells", "Every cell (a Monte Carlo batch; its record in cells/)", header)
    for r in s["rows"]:
        row: list[Cell] = [str(r[k]) for k in keys]
        row += [r["filter"], r["anees"], r["anees_lo"], r["anees_hi"], r["anis"],
                r["rmse_position_m"], r["verdict"] if r["verdict"] != "failed"
                else f"failed: {r['error']}"]  # fmt: skip
        ct.rows.append(row)
    words = []
    for f in s["filters"]:
        good = [r for r in s["rows"] if r["filter"] == f and r["verdict"] == "consistent"]
        if not good:
            words.append(f"{f}: no cell of the grid is consistent.")
            continue
        best = min(good, key=lambda r: r["rmse_position_m"])
        at = ", ".join(f"{k} = {best[k]}" for k in keys)
        words.append(
            f"{f}: {len(good)} of {sum(r['filter'] == f for r in s['rows'])} cells consistent; "
            f"the one with the smallest RMSE is {at} ({best['rmse_position_m']:.4g} m, "
            f"ANEES {best['anees']:.3f})."
        )
    if s["failed"]:
        words.append(f"{len(s['failed'])} cell(s) failed: their rows say why.")
    figures = list(sweep_figures(grid, list(s["filters"]), s["rows"], s["scenario"]).items())
    return title, [
        Section("Grid", tables=[gt]),
        Section("What it says", text=words, tables=[ct]),
        Section("Figures", figures=figures),
    ]

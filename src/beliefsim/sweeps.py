"""`beliefsim sweep`: a grid of filter (or truth) settings, a Monte Carlo batch per cell.

The grid is the product of the ``--grid KEY=V1,V2,...`` options (values are TOML, keys
what ``--set`` takes), times the filters. Every cell is a Monte Carlo batch with the
same seed, so cells differ only in their settings, and each equals ``beliefsim mc``
with those ``--set`` values, that filter and that seed, to the byte: DIR/cells/<i>/ is
that Monte Carlo record. DIR also gets sweep.csv (a row per cell), summary.json and
the figures (anees.png: a heatmap coloured by verdict for two keys, lines for one; a
panel per filter). Cells go out one per task (processes or a Dask cluster); a cell
already written is not run again with ``resume``; a failed cell is reported in its
row and the others go on.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from beliefsim.errors import BeliefsimError, MonteCarloError, ScenarioError
from beliefsim.record.mc import MonteCarloResult, write_mc
from beliefsim.record.outputs import MARK, SWEEP, check_dir, write_dir
from beliefsim.scenarios import _parse_value, dumps, load
from beliefsim.scenarios.values import Scenario

CELLS = "cells"


@dataclass(frozen=True)
class Cell:
    """One cell: its index, its grid values (key -> value) and its filter."""

    index: int
    values: tuple[tuple[str, Any], ...]
    filter: str

    @property
    def name(self) -> str:
        return f"{self.index:03d}-{self.filter}"

    def overrides(self) -> list[str]:
        return [f"{k}={_toml(v)}" for k, v in self.values] + [f"filter.type={self.filter}"]

    def label(self) -> str:
        return ", ".join(f"{k}={_toml(v)}" for k, v in self.values) + f", {self.filter}"


def _toml(v: Any) -> str:
    from beliefsim.scenarios.toml_out import _value

    return _value(v)


def parse_grid(options: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``KEY=V1,V2,...`` options as (key, values); values parsed as TOML (a list value
    in brackets stays one value: ``[[0.1]]``)."""
    grid: list[tuple[str, list[Any]]] = []
    for opt in options:
        key, eq, text = opt.partition("=")
        key = key.strip()
        if not eq or not key:
            raise BeliefsimError(f"--grid {opt}: expected KEY=V1,V2,...")
        parts = _split_values(text)
        if not parts:
            raise BeliefsimError(f"--grid {key}: expected at least one value, got none")
        if key in [k for k, _ in grid]:
            raise BeliefsimError(f"--grid {key}: expected each key once, got it twice")
        if key == "filter.type":
            raise BeliefsimError("--grid filter.type: expected the filters in --filters instead")
        grid.append((key, [_parse_value(p) for p in parts]))
    if not grid:
        raise BeliefsimError("--grid: expected at least one KEY=V1,V2,...")
    return grid


def _split_values(text: str) -> list[str]:
    """Split on the commas outside brackets."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    if cur.strip():
        out.append(cur.strip())
    return [p for p in out if p]


def cells_of(grid: list[tuple[str, list[Any]]], filters: Sequence[str]) -> list[Cell]:
    """The grid's cells in order: the first key slowest, the filter fastest."""
    keys = [k for k, _ in grid]
    combos = itertools.product(*[vals for _, vals in grid])
    out: list[Cell] = []
    for combo in combos:
        for f in filters:
            out.append(Cell(len(out), tuple(zip(keys, combo, strict=True)), f))
    return out


def cell_scenario(spec: str, base: Sequence[str], cell: Cell, seed: int | None) -> Scenario:
    """The scenario of a cell: the base overrides, then the cell's (ScenarioError names
    the cell)."""
    try:
        return load(spec, [*base, *cell.overrides()], seed=seed)
    except ScenarioError as e:
        raise BeliefsimError(f"cell {cell.index} ({cell.label()}): {e}") from None


def _run_cell(args: tuple[Scenario, int, int, str]) -> tuple[MonteCarloResult | None, str, float]:
    """One task: a cell's batch, or why it failed; and its seconds."""
    from beliefsim.engine.driver import monte_carlo

    sc, runs, seed, engine = args
    t0 = time.perf_counter()
    try:
        return monte_carlo(sc, runs, seed, engine=engine), "", time.perf_counter() - t0
    except BeliefsimError as e:
        return None, str(e).splitlines()[0], time.perf_counter() - t0
    except (ArithmeticError, ValueError, MemoryError) as e:
        return None, f"{type(e).__name__}: {e}", time.perf_counter() - t0


def _same_cell(path: Path, sc: Scenario, runs: int, seed: int) -> bool:
    """Whether ``path`` holds this cell's Monte Carlo record already (``resume``)."""
    try:
        summary = json.loads((path / "summary.json").read_text("utf-8"))
        toml = (path / "scenario.toml").read_text("utf-8")
    except (OSError, ValueError):
        return False
    return (
        summary.get("kind") == "monte_carlo"
        and summary.get("runs") == runs
        and summary.get("seed") == seed
        and toml == dumps(sc)
        and (path / "results.npz").is_file()
    )


def run_sweep(
    spec: str,
    grid: list[tuple[str, list[Any]]],
    filters: Sequence[str],
    runs: int,
    seed: int,
    out: str | Path,
    *,
    base: Sequence[str] = (),
    workers: int = 1,
    dask: str | None = None,
    resume: bool = False,
    engine: str = "auto",
    on_cell: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run every cell (skipping those written when ``resume``) and write DIR; returns
    the summary. ``on_cell(done, runs)`` after each cell (progress)."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs <= 0:
        raise MonteCarloError(f"--runs: expected a positive integer, got {runs!r}")
    if workers <= 0:
        raise MonteCarloError(f"--workers: expected a positive integer, got {workers}")
    root = Path(out)
    check_dir(root, SWEEP)
    cells = cells_of(grid, filters)
    scenarios = [cell_scenario(spec, base, c, seed) for c in cells]  # all checked first
    results: dict[int, tuple[dict[str, Any] | None, str]] = {}
    todo = []
    for c, sc in zip(cells, scenarios, strict=True):
        path = root / CELLS / c.name
        if resume and _same_cell(path, sc, runs, seed):
            results[c.index] = (json.loads((path / "summary.json").read_text("utf-8")), "")
            if on_cell is not None:
                on_cell(len(results), runs)
        else:
            todo.append(c)
    jobs = [(scenarios[c.index], runs, seed, engine) for c in todo]

    def take(c: Cell, got: tuple[MonteCarloResult | None, str, float]) -> None:
        result, err, _ = got
        if result is not None:
            write_mc(result, root / CELLS / c.name)
            results[c.index] = (result.summary(), "")
        else:
            results[c.index] = (None, err)
        if on_cell is not None:
            on_cell(len(results), runs)

    # the index first, so the folder is a sweep's while its cells are written (resume)
    started = {"kind": "sweep", "status": "running", "cells": len(cells), "written_by": MARK}
    write_dir(root, {"summary.json": json.dumps(started, indent=2) + "\n"}, SWEEP)
    if dask is not None:
        _on_dask(dask, todo, jobs, take)
    elif workers > 1 and len(jobs) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(_run_cell, j): c for c, j in zip(todo, jobs, strict=True)}
            for f in _as_completed(futures):
                take(futures[f], f.result())
    else:
        for c, j in zip(todo, jobs, strict=True):
            take(c, _run_cell(j))
    return _write_index(root, spec, grid, filters, runs, seed, cells, results)


def _as_completed(futures: Any) -> Any:
    from concurrent.futures import as_completed

    return as_completed(futures)


def _on_dask(address: str, todo: list[Cell], jobs: list[Any], take: Any) -> None:
    from beliefsim.engine.driver import dask_client

    dd, client = dask_client(address)
    try:
        futures = {
            client.submit(_run_cell, j, pure=False): c for c, j in zip(todo, jobs, strict=True)
        }
        for f in dd.as_completed(list(futures)):
            take(futures[f], f.result())
    finally:
        client.close()


COLUMNS = ["anees", "anees_lo", "anees_hi", "anis", "rmse_position_m", "verdict", "error"]
#: a sweep of an unknown association adds its counts (summary.json map.association)
ASSOCIATION = ("fraction_correct", "duplicates", "new_from_clutter", "missed", "wrong")


def _row(c: Cell, summary: dict[str, Any] | None, err: str) -> dict[str, Any]:
    row: dict[str, Any] = dict(c.values)
    row["filter"] = c.filter
    if summary is None:
        return row | dict.fromkeys(COLUMNS[:-2]) | {"verdict": "failed", "error": err, "n": None}
    v = summary["verdict"]
    lo, hi = v.get("ci95") or (None, None)
    a = summary.get("map", {}).get("association")
    if a is not None:
        row |= {f"association_{k}": a[k] for k in ASSOCIATION}
    return row | {
        "anees": v.get("value"),
        "anees_lo": lo,
        "anees_hi": hi,
        "anis": summary.get("mean_anis"),
        "rmse_position_m": summary.get("rmse_position_m"),
        "verdict": v.get("verdict"),
        "error": "",
        "n": summary.get("nees_dof"),
    }


def _write_index(
    root: Path, spec: str, grid: list[tuple[str, list[Any]]], filters: Sequence[str],
    runs: int, seed: int, cells: list[Cell], results: dict[int, tuple[dict[str, Any] | None, str]],
) -> dict[str, Any]:  # fmt: skip
    from beliefsim.record.writer import _json_ready
    from beliefsim.viz.sweep_figures import sweep_figures

    keys = [k for k, _ in grid]
    rows = [_row(c, *results[c.index]) for c in cells]
    extra = [f"association_{k}" for k in ASSOCIATION if any(f"association_{k}" in r for r in rows)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*keys, "filter", *COLUMNS, *extra, "cell"])
    for c, r in zip(cells, rows, strict=True):
        w.writerow(
            [_toml(r[k]) for k in keys]
            + [r["filter"]]
            + ["" if r.get(k) is None else (repr(r[k]) if isinstance(r[k], float) else r[k])
               for k in (*COLUMNS, *extra)]
            + [f"{CELLS}/{c.name}"]
        )  # fmt: skip
    failed = [c.index for c, r in zip(cells, rows, strict=True) if r["verdict"] == "failed"]
    summary = {
        "kind": "sweep",
        "scenario": spec,
        "grid": [{"key": k, "values": vals} for k, vals in grid],
        "filters": list(filters),
        "runs": runs,
        "seed": seed,
        "cells": len(cells),
        "failed": failed,
        "rows": rows,
        "written_by": MARK,
    }
    files: dict[str, str | bytes] = {
        "sweep.csv": buf.getvalue(),
        "summary.json": json.dumps(_json_ready(summary), indent=2, allow_nan=False) + "\n",
    }
    files.update(sweep_figures(grid, list(filters), rows, spec))
    write_dir(root, files, SWEEP)
    return summary

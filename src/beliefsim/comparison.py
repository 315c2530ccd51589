"""`beliefsim compare`: several filters on one truth, one run record each, and a table.

The truth and measurements are simulated once from the seed (the streams of the
SPEC make them independent of the filter); each filter runs over them through
the one runner. Its time per step is measured on that run (best of a few for
the fast filters). Writes OUT/<filter>/ (run records), OUT/compare.json,
OUT/compare.md and the overlaid figures in OUT/figures/.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from beliefsim.filters import registry
from beliefsim.record.mc import MonteCarloResult
from beliefsim.record.model import RunRecord
from beliefsim.record.outputs import (
    COMPARISON,
    MARK_TEXT,
    MONTE_CARLO,
    RUN,
    OutputKind,
    check_dir,
    check_file,
    write_dir,
)
from beliefsim.record.summary import summarize
from beliefsim.record.writer import write_run
from beliefsim.scenarios import load
from beliefsim.scenarios.values import Scenario
from beliefsim.sim import timeline
from beliefsim.sim.runner import filter_rows, smoothed
from beliefsim.sim.streams import make_streams
from beliefsim.sim.truth import simulate


def run_filters(scenarios: Sequence[Scenario]) -> list[tuple[str, RunRecord, float]]:
    """Each scenario's filter over the truth of the first (a data run: over its data):
    (name, record, seconds per step)."""
    data = scenarios[0].data is not None
    rows = (
        timeline.of_data(scenarios[0])
        if data
        else timeline.of_simulation(scenarios[0], simulate(scenarios[0]))
    )
    out = []
    for sc in scenarios:
        name = sc.filter.type
        best = float("inf")
        record = None
        for _ in range(3 if name in ("kf", "ekf", "ukf") else 1):
            filt = registry.make(
                name, make_streams(sc.seed, len(sc.sensors)).filter, sc.filter_params
            )
            t0 = time.perf_counter()
            record = filter_rows(sc, rows, filt)
            best = min(best, time.perf_counter() - t0)
        assert record is not None
        if sc.filter.smooth:
            record = smoothed(record)
        out.append((name, record, best / sc.steps))
    return out


def scenario_for(spec: str, overrides: Sequence[str], seed: int | None, name: str) -> Scenario:
    """The scenario with filter.type = name, keeping the overrides that apply to it.

    An override of another filter's option (filter.particles for the UKF) is
    dropped, so one command line can tune each filter of a comparison.
    """
    others = {k for f in registry.names() for k in registry.options(f)}
    mine = set(registry.options(name))
    keep = []
    for o in overrides:
        key = o.split("=", 1)[0].strip()
        opt = key[len("filter.") :] if key.startswith("filter.") else ""
        if opt in others and opt not in mine:
            continue
        if opt == "smooth" and name not in ("kf", "ekf", "ukf"):
            continue
        keep.append(o)
    return load(spec, [*keep, f"filter.type={name}"], seed=seed)


def table_rows(
    scenarios: Sequence[Scenario],
) -> tuple[list[tuple[str, RunRecord, float]], list[dict[str, Any]]]:
    """Each scenario's filter over one truth (run_filters), and the comparison's table:
    one row per filter (RMSE, mean NEES and NIS, skipped updates, microseconds per step)."""
    results = run_filters(scenarios)
    rows: list[dict[str, Any]] = []
    for name, record, per_step in results:
        s = summarize(record)
        rows.append(
            {
                "filter": name,
                "rmse_position_m": s["rmse_position_m"],
                "rmse_heading_rad": s["rmse_heading_rad"],
                "mean_nees": s["mean_nees"],
                "mean_nis": s["mean_nis"],
                "updates_skipped": s["updates_skipped"],
                "us_per_step": 1e6 * per_step,
                "record": name,
            }
        )
    return results, rows


def compare(
    spec: str,
    names: Sequence[str],
    overrides: Sequence[str] = (),
    seed: int | None = None,
    out: str | Path | None = None,
) -> Path:
    from beliefsim.viz.plots import FIGURES, label_of, render_all, write_figures

    scenarios = [scenario_for(spec, overrides, seed, name) for name in names]
    scenario = scenarios[0]
    root = Path(out or f"out/compare-{scenario.name}")
    check_comparison(root, names, RUN, [f"{name}.png" for name in FIGURES])
    results, rows = table_rows(scenarios)
    table = {"scenario": scenario.name, "seed": scenario.seed, "filters": rows}
    lines = [
        f"# {scenario.name}, seed {scenario.seed}: {', '.join(names)} on one truth",
        "",
        "| filter | RMSE position (m) | RMSE heading (rad) | mean NEES | mean NIS | us/step |",
        "|---|---|---|---|---|---|",
    ]

    def cell(x: float | None, fmt: str) -> str:
        return "—" if x is None else format(x, fmt)  # none: no truth, no update

    for r in rows:
        lines.append(
            f"| {r['filter']} | {cell(r['rmse_position_m'], '.4g')} | "
            f"{cell(r['rmse_heading_rad'], '.4g')} | {cell(r['mean_nees'], '.3f')} | "
            f"{cell(r['mean_nis'], '.3f')} | {r['us_per_step']:.1f} |"
        )
    write_comparison(root, table, lines)
    for name, record, _ in results:
        write_run(record, root / name)
    write_figures(render_all([(label_of(r), r) for _, r, _ in results]), root / "figures")
    print("\n".join(lines[2:]))
    return root


def check_comparison(
    root: Path, names: Sequence[str], kind: OutputKind = RUN, figures: Sequence[str] = ()
) -> None:
    """Fail before any work when ``root`` could not receive a comparison of ``names``.

    ``root`` must be new, empty or a comparison beliefsim wrote; each ROOT/<name> new
    or an output of ``kind``; each of ``figures`` in ROOT/figures new or written by
    beliefsim (record/outputs.py).
    """
    check_dir(root, COMPARISON)
    for name in names:
        check_dir(root / name, kind)
    for fig in figures:
        check_file(root / "figures" / fig)


def write_comparison(root: Path, table: dict[str, Any], markdown: list[str]) -> Path:
    """ROOT/compare.json (``table``, marked as beliefsim's) and ROOT/compare.md."""
    index = {"written_by": MARK_TEXT, **table}
    files = {
        "compare.json": json.dumps(index, indent=2, default=float) + "\n",
        "compare.md": "\n".join([*markdown, "", MARK_TEXT]) + "\n",
    }
    return write_dir(root, files, COMPARISON)


def mc_table(base: Scenario, runs: int, rows: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """The Markdown table of `mc --filters`: each filter's verdict, NEES, ANIS and RMSE."""
    lines = [
        f"# {base.name}: {runs} runs from seed {base.seed}",
        "",
        "| filter | verdict | time-avg NEES (n) | 95% interval | mean ANIS | RMSE position (m) |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in rows:
        v = s["verdict"]
        ci = f"{v['ci95'][0]:.3f} to {v['ci95'][1]:.3f}" if "ci95" in v else "—"
        val = f"{v.get('value', float('nan')):.3f} ({s['nees_dof']})"
        anis = "—" if s["mean_anis"] is None else f"{s['mean_anis']:.3f}"
        lines.append(
            f"| {name} | {v['verdict']} | {val} | {ci} | {anis} | {s['rmse_position_m']:.4g} |"
        )
    return lines


def compare_mc(
    spec: str,
    overrides: Sequence[str],
    seed: int | None,
    names: Sequence[str],
    runs: int,
    out: str | Path | None,
    batch: Callable[[Scenario], MonteCarloResult],
) -> tuple[Path, list[tuple[MonteCarloResult, Path]], list[str]]:
    """`mc --filters`: a Monte Carlo batch of ``runs`` runs per filter on one truth
    (the same seed), each batch's record in ROOT/<filter>, the table in ROOT/compare.*.
    ``batch`` runs one scenario's batch (the API's monte_carlo with the command's
    options). Returns ROOT, each result with its folder, and the Markdown table."""
    from beliefsim.record.mc import write_mc
    from beliefsim.viz.mc_figures import mc_figures

    scenarios = [scenario_for(spec, overrides, seed, n) for n in names]
    base = scenarios[0]
    root = Path(out or f"out/mc-{base.name}")
    check_comparison(root, names, MONTE_CARLO)  # before any work
    results = [batch(sc) for sc in scenarios]
    rows = [(name, r.summary()) for name, r in zip(names, results, strict=True)]
    lines = mc_table(base, runs, rows)
    table = {"scenario": base.name, "seed": base.seed, "runs": runs}
    write_comparison(root, {**table, "filters": dict(rows)}, lines)
    written = [
        (r, write_mc(r, root / name, mc_figures(r.scenario, r.arrays, r.verdict)))
        for name, r in zip(names, results, strict=True)
    ]
    return root, written, lines

"""The Python API: everything the command line does, from a script or a notebook.

    import beliefsim as bs

    sc = bs.load_scenario("q2b", {"filter.process_noise_scale": 4.0})
    rec = bs.run(sc, seed=7)              # a RunRecord: rec.summary, rec["est_x"], rec.plot()
    rec.save("out/q2b")                   # the bytes `beliefsim run q2b --seed 7` writes
    mc = bs.monte_carlo(sc, runs=1000)    # mc.summary["verdict"], mc.plot("anees")
    cmp = bs.compare(sc, ["ekf", "ukf"])  # cmp.records["ukf"], cmp.table

The names here are the stable ones (``beliefsim.__all__``); everything else is the
implementation and may move. The command line is a layer over these functions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from beliefsim.api.names import EngineName as EngineName
from beliefsim.api.names import FilterType as FilterType
from beliefsim.api.own import build_scenario as build_scenario
from beliefsim.api.results import MC_FIGURES as MC_FIGURES
from beliefsim.api.results import RUN_FIGURES as RUN_FIGURES
from beliefsim.api.results import (
    Animation,
    Comparison,
    MonteCarlo,
    RunRecord,
    Sweep,
)
from beliefsim.errors import BeliefsimError
from beliefsim.record.mc import MonteCarloResult
from beliefsim.scenarios.usercode import shows_users_frames
from beliefsim.scenarios.values import Scenario

__all__ = [
    "Animation",
    "Comparison",
    "EngineName",
    "FilterType",
    "MonteCarlo",
    "RunRecord",
    "Scenario",
    "build_scenario",
    "compare",
    "load_record",
    "load_scenario",
    "monte_carlo",
    "presets",
    "report",
    "run",
    "sweep",
]


def load_scenario(
    preset_or_path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    seed: int | None = None,
) -> Scenario:
    """A preset (``"q2b"``), a scenario file or a record folder, validated.

    ``overrides`` maps dotted keys to values, as ``--set`` does on the command line:
    ``{"filter.process_noise_scale": 4.0, "sensors[0].every": 4}``. A bad value raises
    ``beliefsim.errors.ScenarioError`` naming the field.

    >>> load_scenario("q2b", {"steps": 100}).steps
    100
    """
    from beliefsim.scenarios import load

    return load(str(preset_or_path), seed=seed, values=dict(overrides or {}))


def _scenario(scenario: Scenario | str | Path) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def with_filter(scenario: Scenario, name: str) -> Scenario:
    """``scenario`` with filter ``name`` (its noise model kept, the other filter's
    options dropped; the smoother kept where the filter has one)."""
    from beliefsim.filters import registry
    from beliefsim.scenarios import from_dict

    if name == scenario.filter.type:
        return scenario
    doc = scenario.to_dict()
    old = doc["filter"]
    keep = ("process_noise_scale", "measurement_noise_scale", "process_noise_cov",
            "measurement_noise_cov")  # fmt: skip
    doc["filter"] = {"type": name, **{k: old[k] for k in keep if k in old}}
    if old.get("smooth") and name in ("kf", "ekf", "ukf"):
        doc["filter"]["smooth"] = True
    if name not in registry.names():
        raise BeliefsimError(f"filter: expected one of {', '.join(registry.names())}, got {name!r}")
    root = scenario.data.root if scenario.data is not None else None
    return _with_models(from_dict(doc, scenario.source, root), scenario)


def _with_models(new: Scenario, old: Scenario) -> Scenario:
    """``new`` holding ``old``'s models written in Python (a document cannot carry them)."""
    from dataclasses import replace

    if old.motion.model is None and all(s.model is None for s in old.sensors):
        return new
    return replace(
        new,
        motion=replace(new.motion, model=old.motion.model),
        sensors=tuple(
            replace(s, model=o.model) for s, o in zip(new.sensors, old.sensors, strict=True)
        ),
    )


@shows_users_frames
def run(
    scenario: Scenario | str | Path,
    seed: int | None = None,
    filter_type: FilterType | None = None,
) -> RunRecord:
    """Simulate the scenario (or read its data) and run its filter: ``beliefsim run``.

    ``seed`` and ``filter_type`` (kf, ekf, ukf, pf) replace the scenario's (another
    filter keeps the scenario's noise model).

    >>> run("q1", seed=7).summary["steps"]
    800
    """
    from beliefsim.sim.runner import run as run_scenario

    sc = _scenario(scenario)
    if filter_type is not None:
        sc = with_filter(sc, filter_type)
    if seed is not None:
        sc = sc.with_seed(seed)
    return run_scenario(sc)


def load_record(path: str | Path) -> RunRecord | MonteCarlo:
    """A run record or a Monte Carlo record read back from its folder."""
    from beliefsim.record.outputs import MONTE_CARLO, kind_of

    root = Path(path)
    if root.is_dir() and kind_of(root) is MONTE_CARLO:
        from beliefsim.record.mc import load_mc

        summary, arrays = load_mc(root)
        sc = load_scenario(root / "scenario.toml")
        return MonteCarlo(MonteCarloResult(
            scenario=sc, seed=int(summary["seed"]), runs=int(summary["runs"]), arrays=arrays,
            verdict=summary["verdict"], engine=str(summary.get("engine", "numpy")),
            map_verdict=summary["map"]["verdict"] if "map" in summary else None,
        ))  # fmt: skip
    from beliefsim.record.reader import load_run

    return load_run(root)


@shows_users_frames
def monte_carlo(
    scenario: Scenario | str | Path,
    runs: int,
    seed: int | None = None,
    filter_type: FilterType | None = None,
    *,
    engine: EngineName = "auto",
    chunk: int | None = None,
    workers: int = 1,
    dask: str | None = None,
    keep_runs: bool = False,
    progress: bool = False,
) -> MonteCarlo:
    """``runs`` seeded runs of the scenario and their consistency statistics: ``beliefsim
    mc`` (``seed``: the batch's, default the scenario's; run i has seed
    ``beliefsim.engine.driver.run_seeds(seed, runs)[i]``)."""
    from beliefsim.engine.driver import DEFAULT_CHUNK
    from beliefsim.engine.driver import monte_carlo as batch
    from beliefsim.progress import Progress

    sc = _scenario(scenario)
    if filter_type is not None:
        sc = with_filter(sc, filter_type)
    if seed is not None:
        sc = sc.with_seed(seed)
    with Progress(runs, "runs", label=f"mc {sc.name} {sc.filter.type}", quiet=not progress) as bar:
        result = batch(sc, runs, sc.seed, chunk=DEFAULT_CHUNK if chunk is None else chunk,
                       workers=workers, dask=dask, keep_runs=keep_runs, on_chunk=bar.advance,
                       engine=engine)  # fmt: skip
    return MonteCarlo(result)


@shows_users_frames
def compare(
    scenario: Scenario | str | Path, filters: Sequence[FilterType], seed: int | None = None
) -> Comparison:
    """Each filter over the same truth (``beliefsim compare``), returned, not printed."""
    from beliefsim.comparison import table_rows

    sc = _scenario(scenario)
    if seed is not None:
        sc = sc.with_seed(seed)
    scenarios = [with_filter(sc, f) for f in filters]
    results, rows = table_rows(scenarios)
    return Comparison({n: r for n, r, _ in results}, rows)


@shows_users_frames
def sweep(
    scenario: str | Path,
    grid: Mapping[str, Sequence[Any]] | Sequence[str],
    *,
    runs: int,
    out: str | Path,
    filters: Sequence[FilterType] | None = None,
    seed: int | None = None,
    overrides: Sequence[str] = (),
    workers: int = 1,
    dask: str | None = None,
    resume: bool = False,
    engine: EngineName = "auto",
    progress: bool = False,
) -> Sweep:
    """``beliefsim sweep``: a Monte Carlo batch per cell of the grid (``{key: values}``
    or ``["KEY=V1,V2", ...]``), each equal to ``beliefsim mc`` with those values; written
    to ``out`` (sweep.csv, summary.json, figures, cells/)."""
    from beliefsim import sweeps as sw
    from beliefsim.progress import Progress

    if isinstance(grid, Mapping):
        pairs = [(str(k), list(v)) for k, v in grid.items()]
        if not pairs or any(not v for _, v in pairs):
            raise BeliefsimError("grid: expected each key with at least one value")
    else:
        pairs = sw.parse_grid(list(grid))
    base = load_scenario(scenario, seed=seed) if not overrides else None
    from beliefsim.scenarios import load

    base = base or load(str(scenario), list(overrides), seed=seed)
    names = list(filters) if filters else [base.filter.type]
    total = len(sw.cells_of(pairs, names))
    with Progress(total * runs, "runs", label=f"sweep 0/{total} cells", quiet=not progress) as bar:

        def on_cell(done: int, n: int) -> None:
            bar.label = f"sweep {done}/{total} cells"
            bar.advance(n)

        summary = sw.run_sweep(
            str(scenario), pairs, names, runs, base.seed, out, base=list(overrides),
            workers=workers, dask=dask, resume=resume, engine=engine, on_cell=on_cell,
        )  # fmt: skip
    return Sweep(Path(out), summary)


def presets() -> tuple[str, ...]:
    """The shipped scenarios' names (``beliefsim presets``)."""
    from beliefsim.scenarios import preset_names

    return preset_names()


def report(
    records: Sequence[str | Path | RunRecord | MonteCarlo], out: str | Path, progress: bool = False
) -> list[Path]:
    """``beliefsim report``: an HTML file (figures embedded) and Markdown beside it, of run
    records (several over one truth side by side), a Monte Carlo record or a sweep. Records
    held in memory are saved first beside ``out`` (``<out stem>_records/<i>``), since a
    report is made from records on disk; returns the files written."""
    from beliefsim.reporting import write_report

    out = Path(out)
    paths: list[Path] = []
    for i, r in enumerate(records):
        if isinstance(r, RunRecord | MonteCarlo):
            paths.append(r.save(out.parent / f"{out.stem}_records" / str(i)))
        else:
            paths.append(Path(r))
    return write_report(paths, out, quiet=not progress)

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

import base64
import html
import math
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.errors import BeliefsimError
from beliefsim.record import model as _model
from beliefsim.record.mc import MonteCarloResult
from beliefsim.scenarios.values import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "Animation",
    "Comparison",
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

#: The one-run figures, as ``beliefsim plot`` writes them (``RunRecord.plot(kind)``).
RUN_FIGURES = ("trajectory", "prior", "covariance", "errors", "uncertainty", "consistency")
#: The Monte Carlo figures (``MonteCarlo.plot(kind)``).
MC_FIGURES = ("anees", "anis", "rmse")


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


def _label(obj: Any) -> str:
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


def build_scenario(
    motion: Any,
    sensors: Sequence[tuple[Any, int]],
    *,
    initial_state: Sequence[float],
    initial_cov: Sequence[Sequence[float]],
    steps: int,
    dt: float,
    control: Sequence[float] = (),
    segments: Sequence[Mapping[str, float]] = (),
    filter: str = "ekf",
    seed: int = 0,
    name: str = "custom",
    description: str = "",
) -> Scenario:
    """A scenario over your own models, written in Python (``beliefsim.models.python``
    says what a model class provides): ``sensors`` are (model, every) pairs.

    The truth and the filter use the models as given (the filter's noise scales and
    covariances can be changed as for any scenario). Each model's Jacobians are checked
    against finite differences of its f or h at the initial state and at four states
    drawn around it: a mismatch is a ``beliefsim.errors.ModelError`` naming the model,
    the method, the entry and the size.
    """
    from dataclasses import replace

    from beliefsim.models.python import check_motion, check_sensor
    from beliefsim.scenarios import from_dict

    inputs = tuple(getattr(motion, "input_names", ()))
    names = tuple(motion.state_names)

    def angular(obj: Any, n: int) -> list[bool]:
        return [bool(a) for a in getattr(obj, "angular", (False,) * n)]

    doc: dict[str, Any] = {
        "name": name, "description": description, "seed": seed, "steps": steps, "dt": dt,
        "motion": {"type": "python", "model": _label(motion), "names": list(names),
                   "inputs": list(inputs), "angular": angular(motion, len(names)),
                   "noise_cov": np.asarray(motion.noise_cov, dtype=float).tolist()},
        "initial": {"state": [float(v) for v in initial_state],
                    "cov": np.asarray(initial_cov, dtype=float).tolist()},
        "sensors": [{"type": "python", "every": every, "model": _label(m),
                     "names": list(m.names), "angular": angular(m, len(m.names)),
                     "noise_cov": np.asarray(m.noise_cov, dtype=float).tolist()}
                    for m, every in sensors],
        "filter": {"type": filter},
    }  # fmt: skip
    if inputs:
        doc["control"] = dict(zip(inputs, [float(c) for c in control], strict=True))
        if segments:
            doc["control"]["segments"] = [dict(g) for g in segments]
    sc = from_dict(doc, "python")
    sc = replace(
        sc,
        motion=replace(sc.motion, model=motion),
        sensors=tuple(
            replace(spec, model=m) for spec, (m, _) in zip(sc.sensors, sensors, strict=True)
        ),
    )
    rng = np.random.default_rng(0)
    m0, P0 = sc.initial_mean(), sc.initial_covariance()
    L = np.linalg.cholesky(P0 + 1e-2 * np.eye(len(m0)))
    states = [m0] + [m0 + L @ rng.standard_normal(len(m0)) for _ in range(4)]
    u0 = sc.controls()[0] if steps else np.zeros(len(inputs))
    check_motion(sc.truth_motion(), states, u0)  # type: ignore[arg-type]
    for model in sc.filter_sensors():
        check_sensor(model, states)  # type: ignore[arg-type]
    return sc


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


class RunRecord(_model.RunRecord):
    """One run: its arrays, and what the commands make of them.

    ``rec.summary`` is summary.json's document; ``rec["est_x"]`` (any steps.csv column)
    an array with one entry per row; ``rec.columns`` all of them; ``rec.to_dataframe()``
    the table as pandas; ``rec.save(dir)`` the run record; ``rec.plot(kind)`` a figure;
    ``rec.animate()`` the animation inline.
    """

    @classmethod
    def of(cls, record: _model.RunRecord) -> RunRecord:
        """The API's view of a record the library made."""
        if isinstance(record, cls):
            return record
        return cls(**{f.name: getattr(record, f.name) for f in fields(record)})

    @property
    def summary(self) -> dict[str, Any]:
        """summary.json's document (RMSE, mean NEES and NIS, covariance change, ...)."""
        from beliefsim.record.summary import summarize

        return summarize(self)

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """Every steps.csv column as an array (NaN where the file has an empty cell)."""
        from beliefsim.record.schema import columns as names
        from beliefsim.record.schema import cov_pairs

        sc = self.scenario
        out: dict[str, np.ndarray] = {
            "k": self.k,
            "t": self.t,
            "event": np.array([_model.EVENTS[e] for e in self.event.tolist()]),
        }
        if sc.labelled:
            out["sensor"], out["landmark"] = self.sensor, self.landmark
        for i, u in enumerate(sc.input_names):
            out[u] = self.u[:, i]
        s = self.state_names
        for i, x in enumerate(s):
            out[f"true_{x}"] = self.truth[:, i]
        for i, x in enumerate(s):
            out[f"est_{x}"] = self.mean[:, i]
        for a, b in cov_pairs(len(s)):
            out[f"P_{s[a]}_{s[b]}"] = self.cov[:, a, b]
        for i, m in enumerate(self.measurement_names):
            out[f"z_{m}"] = self.z[:, i]
        for i, m in enumerate(self.measurement_names):
            out[f"nu_{m}"] = self.nu[:, i]
        out["nis"], out["nees"] = self.nis, self.nees
        assert list(out) == names(s, self.measurement_names, sc.labelled, sc.input_names)
        return out

    def __getitem__(self, column: str) -> np.ndarray:
        cols = self.columns
        if column not in cols:
            raise KeyError(f"{column!r}: expected a steps.csv column ({', '.join(cols)})")
        return cols[column]

    def to_dataframe(self) -> Any:
        """The steps as a pandas DataFrame, one row per event (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise BeliefsimError("to_dataframe: needs pandas: pip install pandas") from None
        return pd.DataFrame(self.columns)

    def save(self, out: str | Path) -> Path:
        """Write the run record to ``out``: the same bytes as ``beliefsim run --out``."""
        from beliefsim.record.writer import write_run

        return write_run(self, out)

    def plot(
        self, kind: str = "trajectory", *others: RunRecord, labels: Sequence[str] = ()
    ) -> Figure:
        """A figure of ``beliefsim plot``: one of RUN_FIGURES, this record (and ``others``
        over the same truth) drawn together."""
        from beliefsim.viz import plots

        if kind not in plots.FIGURES:
            raise BeliefsimError(f"plot: expected one of {', '.join(plots.FIGURES)}, got {kind!r}")
        recs = [self, *others]
        names = list(labels) or [plots.label_of(r) for r in recs]
        labelled = list(zip(names, recs, strict=True))
        plots.same_truth(labelled)
        return _shown_inline(plots.FIGURES[kind](labelled))

    def animate(
        self, fps: float = 10.0, speed: float | None = None, size: tuple[int, int] = (800, 600)
    ) -> Animation:
        """The animation as a GIF a notebook shows inline (needs pygame: the viz extra)."""
        return _animation([(self.scenario.filter.type, self)], fps, speed, size)

    def _repr_html_(self) -> str:
        s = self.summary
        rows = [
            ("scenario", s["scenario"]), ("filter", s["filter"]), ("seed", s["seed"]),
            ("steps", s["steps"]), ("updates applied", f"{s['updates_applied']}/{s['updates']}"),
            ("RMSE position (m)", s["rmse_position_m"]),
            ("RMSE heading (rad)", s["rmse_heading_rad"]),
            ("mean NEES", s["mean_nees"]), ("mean NIS", s["mean_nis"]),
        ]  # fmt: skip
        return _table(rows) + _figure_html(self.plot("trajectory"))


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

    scene = Scene(records, size=size)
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


def run(
    scenario: Scenario | str | Path, seed: int | None = None, filter: str | None = None
) -> RunRecord:
    """Simulate the scenario (or read its data) and run its filter: ``beliefsim run``.

    ``seed`` and ``filter`` (a filter name: kf, ekf, ukf, pf) replace the scenario's.

    >>> run("q1", seed=7).summary["steps"]
    800
    """
    from beliefsim.sim.runner import run as run_scenario

    sc = _scenario(scenario)
    if filter is not None:
        sc = with_filter(sc, filter)
    if seed is not None:
        sc = sc.with_seed(seed)
    return RunRecord.of(run_scenario(sc))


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
        ))  # fmt: skip
    from beliefsim.record.reader import load_run

    return RunRecord.of(load_run(root))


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

    def plot(self, kind: str = "anees") -> Figure:
        """One of MC_FIGURES: ANEES with its band, ANIS, RMSE over time."""
        from beliefsim.viz.mc_figures import mc_figure

        r = self.result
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


def monte_carlo(
    scenario: Scenario | str | Path,
    runs: int,
    seed: int | None = None,
    filter: str | None = None,
    *,
    engine: str = "auto",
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
    if filter is not None:
        sc = with_filter(sc, filter)
    if seed is not None:
        sc = sc.with_seed(seed)
    with Progress(runs, "runs", label=f"mc {sc.name} {sc.filter.type}", quiet=not progress) as bar:
        result = batch(sc, runs, sc.seed, chunk=DEFAULT_CHUNK if chunk is None else chunk,
                       workers=workers, dask=dask, keep_runs=keep_runs, on_chunk=bar.advance,
                       engine=engine)  # fmt: skip
    return MonteCarlo(result)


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


def compare(
    scenario: Scenario | str | Path, filters: Sequence[str], seed: int | None = None
) -> Comparison:
    """Each filter over the same truth (``beliefsim compare``), returned, not printed."""
    from beliefsim.comparison import table_rows

    sc = _scenario(scenario)
    if seed is not None:
        sc = sc.with_seed(seed)
    scenarios = [with_filter(sc, f) for f in filters]
    results, rows = table_rows(scenarios)
    return Comparison({n: RunRecord.of(r) for n, r, _ in results}, rows)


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


def sweep(
    scenario: str | Path,
    grid: Mapping[str, Sequence[Any]] | Sequence[str],
    *,
    runs: int,
    out: str | Path,
    filters: Sequence[str] | None = None,
    seed: int | None = None,
    overrides: Sequence[str] = (),
    workers: int = 1,
    dask: str | None = None,
    resume: bool = False,
    engine: str = "auto",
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
    from beliefsim.report import write_report

    out = Path(out)
    paths: list[Path] = []
    for i, r in enumerate(records):
        if isinstance(r, RunRecord | MonteCarlo):
            paths.append(r.save(out.parent / f"{out.stem}_records" / str(i)))
        else:
            paths.append(Path(r))
    return write_report(paths, out, quiet=not progress)

"""What each `beliefsim` command does with its parsed arguments: calls the library,
prints what it wrote. Library logic lives below (compare, report, engine, ...).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from beliefsim import _log
from beliefsim.errors import BeliefsimError

if TYPE_CHECKING:
    from beliefsim.record.mc import MonteCarloResult
    from beliefsim.scenarios import Scenario


def _overrides(args: argparse.Namespace) -> list[str]:
    """--set entries, then --filter and --smooth where the command has them."""
    out = list(args.overrides)
    if getattr(args, "filter", None):
        out.append(f"filter.type={args.filter}")
    if getattr(args, "smooth", False):
        out.append("filter.smooth=true")
    return out


def _cmd_report(args: argparse.Namespace) -> int:
    from beliefsim.reporting import write_report

    out = args.out or f"{args.records[0]}/report.html"
    for path in write_report(args.records, out, quiet=args.quiet):
        if path.suffix in (".html", ".md"):
            print(path)
    return 0


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise BeliefsimError(
            f"--size: expected WIDTHxHEIGHT such as 1000x760, got {text!r}"
        ) from None
    if w < 320 or h < 240:
        raise BeliefsimError(f"--size: expected at least 320x240, got {text!r}")
    return w, h


def _animate(records: list[tuple[str, object]], args: argparse.Namespace) -> int:
    import os

    from beliefsim.viz.scene import Scene
    from beliefsim.viz.view import DEFAULT_SPEED, ViewState, require_pygame

    size = _parse_size(args.size)
    speed = DEFAULT_SPEED if args.speed is None else args.speed
    if not speed > 0:
        raise BeliefsimError(f"--speed: expected a positive number, got {speed}")
    require_pygame()
    scene = Scene(records, exaggerate=args.exaggerate, size=size,  # type: ignore[arg-type]
                  interactive=not args.save)  # fmt: skip
    state = ViewState(speed=speed)
    if args.save:
        from beliefsim.viz.export import export

        path = export(scene, args.save, fps=args.fps, speed=speed, state=state, quiet=args.quiet)
        print(path)
        return 0
    headless = os.environ.get("SDL_VIDEODRIVER") in ("dummy", "offscreen")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and not headless:
        raise BeliefsimError("animate: no display to open a window on; use --save FILE.gif")
    from beliefsim.viz.window import play

    keys = [k for k in args.keys.split(",") if k]
    for shot in play(scene, state, keys=keys, screenshots=args.screenshots):
        print(shot)
    return 0


def _filters_arg(text: str) -> list[str]:
    from beliefsim.filters import registry

    names = [f.strip() for f in text.split(",") if f.strip()]
    if not names:
        raise BeliefsimError(f"--filters: expected comma-separated filter names, got {text!r}")
    for f in names:
        if f not in registry.names():
            raise BeliefsimError(
                f"--filters: expected names from {', '.join(registry.names())}, got {f!r}"
            )
    if len(set(names)) < len(names):
        raise BeliefsimError(f"--filters: expected each filter once, got {text!r}")
    return names


def _cmd_compare(args: argparse.Namespace) -> int:
    from beliefsim.comparison import compare

    names = _filters_arg(args.filters)
    out = compare(args.scenario, names, args.overrides, args.seed, args.out)
    print(f"-> {out}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from beliefsim import api
    from beliefsim.scenarios import load

    base = load(args.scenario, _overrides(args), seed=args.seed)
    filters = _filters_arg(args.filters) if args.filters else [base.filter.type]
    out = args.out or f"out/sweep-{base.name}"
    names = cast("list[api.FilterType]", filters)  # checked by the scenario's filter table
    result = api.sweep(
        args.scenario, list(args.grid), filters=names, runs=args.runs,
        seed=base.seed, out=out, overrides=list(_overrides(args)), workers=args.workers,
        dask=args.dask, resume=args.resume, engine=args.engine, progress=not args.quiet,
    )  # fmt: skip
    s = result.summary
    print(f"{base.name}: {s['cells']} cells x {s['runs']} runs (seed {s['seed']}) -> {out}")
    for r in s["rows"]:
        vals = ", ".join(f"{g['key']}={r[g['key']]!r}" for g in s["grid"])
        if r["verdict"] == "failed":
            print(f"  {vals}, {r['filter']}: failed: {r['error']}")
        else:
            pairs = ""
            if r.get("association_fraction_correct") is not None:
                pairs = (f", paired right {100 * r['association_fraction_correct']:.2f}%, "
                         f"{r['association_duplicates']} duplicate(s)")  # fmt: skip
            print(f"  {vals}, {r['filter']}: ANEES {r['anees']:.3f} "
                  f"({r['anees_lo']:.3f}-{r['anees_hi']:.3f}) {r['verdict']}, "
                  f"RMSE {r['rmse_position_m']:.4g} m{pairs}")  # fmt: skip
    return 1 if s["failed"] else 0


def _cmd_import(args: argparse.Namespace) -> int:
    import json

    from beliefsim import plaza, victoria
    from beliefsim.record.outputs import IMPORT, MARK, check_dir, write_dir

    check_dir(Path(args.out), IMPORT)
    convert = plaza.convert if args.format == "plaza" else victoria.convert
    files: dict[str, str | bytes] = dict(convert(Path(args.file)))
    files["import.json"] = (
        json.dumps(
            {"kind": "import", "format": args.format, "source": str(args.file), "written_by": MARK},
            indent=2,
        )
        + "\n"
    )
    path = write_dir(Path(args.out), files, IMPORT)
    also = (f"; ids hidden: beliefsim run {Path(path) / 'hidden-ids.toml'}"
            if "hidden-ids.toml" in files else "")  # fmt: skip
    print(f"{args.file} -> {path} (run it: beliefsim run {path}{also})")
    return 0


def _cmd_drive(args: argparse.Namespace) -> int:
    import os

    from beliefsim.drive import drive
    from beliefsim.record.writer import check_writable, write_run
    from beliefsim.scenarios import load
    from beliefsim.viz.view import require_pygame

    scenario = load(args.scenario, _overrides(args), seed=args.seed)
    out = args.out or f"out/drive-{scenario.name}"
    check_writable(out)
    if not args.speed > 0:
        raise BeliefsimError(f"--speed: expected a positive number, got {args.speed}")
    size = _parse_size(args.size)
    require_pygame()
    headless = os.environ.get("SDL_VIDEODRIVER") in ("dummy", "offscreen")
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and not headless:
        raise BeliefsimError("drive: no display to open a window on")
    keys = [k for k in args.keys.split(",") if k]
    record = drive(scenario, args.speed, size, keys=keys, max_steps=args.max_steps)
    path = write_run(record, out)
    print(f"{scenario.name} driven for {int(record.k[-1])} steps -> {path}")
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    return _animate(_load_records(args.records), args)


def _load_records(paths: Sequence[str]) -> list[tuple[str, object]]:
    from beliefsim.record.reader import load_run
    from beliefsim.viz.plots import labels_for

    return list(labels_for([(load_run(p), p) for p in paths]))


def _mc_batches(paths: Sequence[str]) -> list[Any] | None:
    """Two or more paths, every one a Monte Carlo record: (label, scenario, arrays,
    verdict) each, labelled by its folder; run records (or one path): None; a mix: a
    one-line error."""
    from beliefsim.record.mc import load_mc
    from beliefsim.record.outputs import MONTE_CARLO, kind_of
    from beliefsim.scenarios import load

    mc = [Path(p).is_dir() and kind_of(Path(p)) is MONTE_CARLO for p in paths]
    if not any(mc) or len(paths) == 1:  # one batch: its figures are in its folder already
        return None
    if not all(mc):
        bad = paths[mc.index(False)]
        raise BeliefsimError(f"plot: expected Monte Carlo records only, as {paths[0]} is, "
                             f"got a run record {bad}")  # fmt: skip
    out = []
    for p in paths:
        summary, arrays = load_mc(p)
        out.append((Path(p).name, load(str(Path(p) / "scenario.toml")), arrays,
                    summary["verdict"]))  # fmt: skip
    times = {(b[1].steps, b[1].dt) for b in out}
    if len(times) > 1:
        said = ", ".join(f"{k} steps of {d} s" for k, d in sorted(times))
        raise BeliefsimError(
            f"plot: expected batches on one time axis (the same steps and dt), got {said}"
        )
    return out


def _cmd_plot(args: argparse.Namespace) -> int:
    from beliefsim.viz._mpl import FORMATS
    from beliefsim.viz.plots import render_all, write_figures

    if args.format not in FORMATS:
        raise BeliefsimError(f"--format: expected one of {', '.join(FORMATS)}, got {args.format!r}")
    if not args.scale > 0:
        raise BeliefsimError(f"--scale: expected a positive number, got {args.scale}")
    batches = _mc_batches(args.records)
    if batches is not None:  # Monte Carlo records: their ANEES side by side
        from beliefsim.viz._mpl import figure_bytes
        from beliefsim.viz.mc_figures import batches_figure

        kinds = ["anees"] + (["anees-map"] if all("anees_map" in b[2] for b in batches) else [])
        files = {f"{k}.{args.format}": figure_bytes(batches_figure(batches, k), args.format)
                 for k in kinds}  # fmt: skip
    else:
        records = _load_records(args.records)
        files = render_all(records, args.format, args.scale)  # type: ignore[arg-type]
    out = args.out or f"{args.records[0]}/figures"
    for path in write_figures(files, out):
        print(path)
    return 0


def _cmd_mc(args: argparse.Namespace) -> int:
    from beliefsim.scenarios import load

    if args.runs <= 0:
        from beliefsim.errors import MonteCarloError

        raise MonteCarloError(f"--runs: expected a positive integer, got {args.runs}")
    if args.filters:
        from beliefsim.comparison import compare_mc

        names = _filters_arg(args.filters)
        _, written, lines = compare_mc(
            args.scenario, list(args.overrides), args.seed, names, args.runs, args.out,
            lambda sc: _mc_batch(sc, args).result,
        )  # fmt: skip
        for result, path in written:
            _mc_said(result, path)
        print("\n".join(lines[2:]))
        return 0
    from beliefsim.record.outputs import MONTE_CARLO, check_dir

    scenario = load(args.scenario, _overrides(args), seed=args.seed)
    out = args.out or f"out/mc-{scenario.name}"
    check_dir(Path(out), MONTE_CARLO)
    batch = _mc_batch(scenario, args)
    _mc_said(batch.result, batch.save(out))
    _compile_hint(scenario, args, batch.result.engine)
    return 0


def _mc_batch(scenario: Scenario, args: argparse.Namespace) -> Any:
    """The API's Monte Carlo batch (``api.MonteCarlo``) with the command's options."""
    from beliefsim import api

    return api.monte_carlo(
        scenario,
        args.runs,
        chunk=args.chunk,
        workers=args.workers,
        dask=args.dask,
        keep_runs=args.keep_runs,
        engine=args.engine,
        progress=not args.quiet,
    )


def _compile_hint(scenario: Scenario, args: argparse.Namespace, engine: str) -> None:
    """Say so when ``auto`` ran numpy only because the compiled kernels are not built."""
    from beliefsim.engine import driver, fast

    if args.quiet or args.engine != "auto" or engine != "numpy":
        return
    if driver.would_compile(scenario, args.keep_runs, args.runs) and fast.built_by_compile(
        scenario
    ):
        print(driver.COMPILE_HINT, file=sys.stderr)


def _mc_said(result: MonteCarloResult, path: Path) -> None:
    """What ``mc`` prints for a batch written to ``path``."""
    scenario, s = result.scenario, result.summary()
    print(
        f"{scenario.name} {scenario.filter.type}: {s['runs']} runs from seed {scenario.seed} "
        f"-> {path}"
    )
    print("  " + result.verdict.get("words", result.verdict["verdict"]))
    if s["mean_anis"] is not None:
        print(
            f"  mean ANIS {s['mean_anis']:.3f} (m={s['nis_dof']}); ANEES inside its band at "
            f"{100 * (s['fraction_steps_anees_inside_band'] or 0):.1f}% of steps"
        )
    if "map" in s:  # SLAM: the whole state's consistency, and the map's error
        m = s["map"]
        print(f"  robot and map: {m['verdict'].get('words', m['verdict']['verdict'])}")
        if m["rmse_m_end"] is not None:
            print(f"  map RMSE at the end {m['rmse_m_end']:.3f} m")
        if "association" in m:
            a = m["association"]
            print(
                f"  association: {100 * (a['fraction_correct'] or 0):.2f}% of the measurements of "
                f"landmarks paired right, {a['missed']} missed; {a['duplicates']} duplicate(s), "
                f"{a['new_from_clutter']} landmark(s) from clutter in {s['runs']} runs"
            )


def _cmd_run(args: argparse.Namespace) -> int:
    from beliefsim import api
    from beliefsim.scenarios import load

    scenario = load(args.scenario, _overrides(args), seed=args.seed)
    out = args.out or f"out/{scenario.name}"
    _warn_about(scenario)
    record = api.run(scenario)
    path = record.save(out)
    s = record.summary
    parts = []
    if s["rmse_position_m"] is not None:
        parts.append(f"rmse {_position(scenario)} {s['rmse_position_m']:.4g}{_unit(scenario)}")
    if s["rmse_heading_rad"] is not None:
        parts.append(f"heading {s['rmse_heading_rad']:.4g} rad")
    if s["mean_nees"] is not None:
        parts.append(f"mean NEES {s['mean_nees']:.3f} (n={s['nees_dof']})")
    if s["mean_nis"] is not None:
        parts.append(f"mean NIS {s['mean_nis']:.3f}")
    print(
        f"{scenario.name} seed {scenario.seed} {scenario.filter.type}: {s['steps']} steps, "
        f"{s['updates_applied']}/{s['updates']} updates -> {path}"
    )
    print("  " + (", ".join(parts) or "no truth: no errors"))
    if "landmarks_estimated" in s:
        _say_map(s)
    if s["updates_skipped"]:
        print(f"  {s['updates_skipped']} update(s) skipped: see {path}/summary.json")
    if s.get("updates_rejected"):
        print(f"  {s['updates_rejected']} measurement(s) rejected by the gate (NIS above it)")
    if s.get("smoother"):
        sm = s["smoother"]
        kind = "full SLAM, smoothed.csv, smoothed_map.csv" if sm["type"] == "full_slam" else (
            "RTS, smoothed.csv")  # fmt: skip
        said = (
            [f"rmse {_position(scenario)} {sm['rmse_position_m']:.4g}{_unit(scenario)}"]
            if sm.get("rmse_position_m")
            else []
        )
        if sm.get("map_rmse_m") is not None:
            said.append(f"map {sm['map_rmse_m']:.4g} m")
        print(f"  smoothed ({kind}): {', '.join(said) or 'no truth: no errors'}")
    if s.get("filter_notes"):
        print(f"  {len(s['filter_notes'])} filter note(s): see {path}/summary.json")
    if args.animate:
        ns = argparse.Namespace(save=None, fps=15.0, speed=None, exaggerate=1.0, size="1000x760",
                                keys="", screenshots=".", quiet=False)  # fmt: skip
        return _animate(_load_records([str(path)]), ns)
    return 0


def _say_map(s: dict[str, Any]) -> None:
    """A SLAM run's map, and with an unknown association how its measurements went."""
    rmse = s.get("map_rmse_m")
    print(f"  map: {s['landmarks_estimated']} landmarks"
          + (f", RMSE {rmse:.3f} m against the truth" if rmse is not None else ""))  # fmt: skip
    a = s.get("association")
    if a:
        real = a["measurements"] - a["clutter"]
        clutter = (
            f"{a['clutter_rejected']}/{a['clutter']} false reports rejected, "
            f"{a['new_from_clutter']} landmark(s) from them, "
            if a["clutter"]
            else ""  # recorded data, or a sensor without clutter: nothing to say
        )
        print(
            f"  association: {a['correct']}/{real} measurements of landmarks paired right, "
            f"{a['wrong']} wrong, {a['missed']} missed; {clutter}{a['duplicates']} duplicate(s)"
        )


def _describe(scenario: object) -> str:
    from beliefsim.scenarios import Scenario

    assert isinstance(scenario, Scenario)
    data = scenario.data is not None

    def sensor(s: Any) -> str:
        kind = s.type if len(s.landmarks) < 2 else f"{s.type} of {len(s.landmarks)} landmarks"
        return f"{kind} from the data" if data else f"{kind} every {s.every}"

    sensors = ", ".join(sensor(s) for s in scenario.sensors) or "no sensors"
    steps = (
        f"{scenario.steps} steps from {scenario.data.paths['controls']}"
        if data
        else f"{scenario.steps} steps of {scenario.dt:g} s"
    )
    return f"{scenario.motion.type} motion, {sensors}, {scenario.filter.type}, {steps}"


def _position(scenario: Scenario) -> str:
    """What rmse_position_m is over: the position, or the first two states of a state
    without x and y (a pendulum's angle and rate)."""
    return "position" if scenario.planar else "(" + ", ".join(scenario.state_names[:2]) + ")"


def _unit(scenario: Scenario) -> str:
    return " m" if scenario.planar else ""


def _warn_about(scenario: Scenario) -> None:
    """Log what `validate` would warn about (a sensor that never reports, a long run)."""
    from beliefsim.scenarios.advice import warnings_of

    for line in warnings_of(scenario):
        _log.get("beliefsim").warning(line)


def _cmd_validate(args: argparse.Namespace) -> int:
    from beliefsim.errors import ScenarioErrors
    from beliefsim.scenarios import load
    from beliefsim.scenarios.advice import warnings_of

    try:
        scenario = load(args.scenario, args.overrides)
    except ScenarioErrors as e:  # every error of the file, one per line
        for err in e.errors:
            print(str(err), file=sys.stderr)
        return 2
    from beliefsim.sim.truth import out_of_reach

    for line in [*warnings_of(scenario), *out_of_reach(scenario)]:
        print(f"warning: {line}", file=sys.stderr)
    named = (
        args.scenario if args.scenario == scenario.name else f"{args.scenario} ({scenario.name})"
    )
    print(f"ok: {named}: {_describe(scenario)}")
    refs = [("motion", scenario.motion.ref)]
    refs += [(f"sensors[{j}]", s.ref) for j, s in enumerate(scenario.sensors)]
    for field, ref in refs:  # a scenario naming Python code runs that code: say which
        if ref is not None:
            print(f"  {field}: imports {ref.name} from {ref.file or 'the Python path'}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from beliefsim.record.reader import load_run
    from beliefsim.viz.rerun_export import export_rrd, require_rerun

    require_rerun()  # before reading the record: a missing extra is said at once
    record = load_run(args.record)
    path = export_rrd(record, args.rrd)
    print(f"{record.scenario.name}: {len(record.step_end())} steps -> {path} (open: rerun {path})")
    return 0


def _cmd_completion(args: argparse.Namespace) -> int:
    import shtab

    from beliefsim.cli.parser import _build_parser

    parser = _build_parser()  # every command's arguments
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                for a in sub._actions:
                    if a.dest in ("scenario", "record", "records", "out", "file"):
                        a.complete = shtab.FILE
    sys.stdout.write(shtab.complete(parser, shell=args.shell))
    return 0


def _cmd_keys(args: argparse.Namespace) -> int:
    from beliefsim.scenarios.reference import sections

    print("\n\n".join("\n".join(block) for block in sections(args.table)))
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from beliefsim.scenarios import dumps, load

    scenario = load(args.scenario, _overrides(args), seed=args.seed)
    data = scenario.data
    if data is not None:  # absolute paths: the printed file runs from anywhere
        paths = {k: v if not isinstance(v, str) else str((data.root / v).resolve())
                 for k, v in data.paths.items()}  # fmt: skip
        scenario = replace(scenario, data=replace(data, paths=paths))
    text = dumps(scenario)
    refs = [scenario.motion.ref, *(s.ref for s in scenario.sensors)]
    modules = dict.fromkeys((r.module, r.file) for r in refs if r is not None)
    notes = [f"# imports the module {m} ({f or 'the Python path'}): keep this file beside "
             "it, or put its folder on PYTHONPATH\n" for m, f in modules]  # fmt: skip
    text = "".join(notes) + text
    sys.stdout.write(text)
    return 0


def _cmd_compile(args: argparse.Namespace) -> int:
    from beliefsim.engine import fast
    from beliefsim.errors import MonteCarloError

    if not fast.available():
        raise MonteCarloError(
            "compile: the compiled engine needs numba: pip install 'beliefsim[fast]'"
        )
    print("compiling the Monte Carlo kernels into numba's cache (one to two minutes at first)")
    for names, seconds in fast.build():
        print(f"  {names}: {seconds:.1f} s")
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    from beliefsim.scenarios import load, preset_names

    names = preset_names()
    width = max(len(n) for n in names)
    for name in names:
        sc = load(name)
        print(f"{name:<{width}}  {sc.description}")
    return 0

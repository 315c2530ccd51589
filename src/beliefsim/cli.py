"""The `beliefsim` command: parses, calls the library, maps errors to exit codes.

Exit codes: 0 success; 2 bad input (one line on stderr naming the problem, no
traceback unless --debug); 130 interrupted. No output is left behind on failure.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from beliefsim import _log
from beliefsim._version import __version__
from beliefsim.errors import BeliefsimError

if TYPE_CHECKING:
    from beliefsim.record.mc import MonteCarloResult
    from beliefsim.scenarios import Scenario

EXAMPLES_RUN = """\
examples:
  beliefsim run q1 --seed 7 --out out/q1
  beliefsim run out/q1/scenario.toml --out out/q1-again      # the same bytes
  beliefsim run q2b --set filter.process_noise_scale=4 --out out/q2b-mistuned
  beliefsim run q2a --set sensors[0].every=4 --set steps=2000 --out out/q2a-fast
  beliefsim run q2b --filter ekf --seed 3
"""

EXAMPLES_MC = """\
examples:
  beliefsim mc q2b --runs 1000 --seed 0 --out out/mc-q2b
  beliefsim mc q2b --runs 1000 --seed 0 --set filter.process_noise_scale=0.1 --out out/mc-over
  beliefsim mc q1 --runs 100000 --workers 2 --out out/mc-q1
  beliefsim run q2b --seed <a seed from results.npz>     # replays one run of the batch
"""

EXAMPLES_TOP = """\
examples:
  beliefsim presets
  beliefsim run q1 --seed 7 --out out/q1
  beliefsim validate my-scenario.toml
  beliefsim mc q2b --runs 1000 --seed 0 --out out/mc-q2b
"""


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors on one line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _set_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario entry, value in TOML syntax (repeatable)",
    )


SCENARIO_HELP = (
    "a preset (q1, q2a, q2b: see `beliefsim presets`), a .toml file or a record directory "
    "(its scenario.toml); a preset name wins over a folder of that name: write ./q2b for it"
)


def _scenario_options(p: argparse.ArgumentParser, filter_option: bool = True) -> None:
    """The scenario argument (and --filter) of run, validate, mc, compare and drive."""
    p.add_argument("scenario", help=SCENARIO_HELP)
    if filter_option:
        from beliefsim.filters.registry import names

        p.add_argument(
            "--filter", help=f"the filter to run (sets filter.type): {', '.join(names())}"
        )


def _overrides(args: argparse.Namespace) -> list[str]:
    """--set entries, then --filter and --smooth where the command has them."""
    out = list(args.overrides)
    if getattr(args, "filter", None):
        out.append(f"filter.type={args.filter}")
    if getattr(args, "smooth", False):
        out.append("filter.smooth=true")
    return out


class _Unused:
    """Stands in for the parser of a command this invocation does not run: its
    arguments are never added (building every command's parser costs a few ms of
    every start; ``beliefsim -h`` and an unknown command still build them all)."""

    def add_argument(self, *args: Any, **kwargs: Any) -> None:
        return None


def _command_in(argv: Sequence[str] | None) -> str | None:
    """The command named on the command line, if it is one of ours."""
    words = list(sys.argv[1:] if argv is None else argv)
    for w in words:
        if not w.startswith("-"):
            return w if w in COMMANDS else None
    return None


def _build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only``, the other commands are listed but get no arguments."""
    p = _Parser(
        prog="beliefsim",
        description="Simulate 2D mobile robots and estimate their state with Bayesian filters.",
        epilog=EXAMPLES_TOP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"beliefsim {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logging")
    real = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    real.required = True

    class _Sub:
        def add_parser(self, name: str, **kwargs: Any) -> Any:
            if only is not None and name != only:
                real.add_parser(name, help=kwargs.get("help"))
                return _Unused()
            return real.add_parser(name, **kwargs)

    sub = _Sub()

    r = sub.add_parser(
        "run",
        help="simulate a scenario, run its filter, write a run record",
        description="Simulate a scenario (a preset name or a .toml file), run its filter and "
        "write the run record: scenario.toml, steps.csv, summary.json.",
        epilog=EXAMPLES_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_options(r)
    r.add_argument("--seed", type=int, help="the run's seed (default: the scenario's)")
    r.add_argument("--out", help="output directory (default: out/<scenario name>)")
    r.add_argument("--animate", action="store_true", help="then play the record in a window")
    r.add_argument(
        "--smooth", action="store_true", help="add the RTS smoother's estimate (smoothed.csv)"
    )
    _set_option(r)

    v = sub.add_parser(
        "validate",
        help="check a scenario file and print what it describes",
        description="Validate a scenario (file or preset) without running it: every error "
        "of the file is listed, one per line (exit 2); warnings say what would surprise.",
        epilog="examples:\n  beliefsim validate my-scenario.toml\n"
        "  beliefsim validate q2b --set sensors[0].every=4\n"
        "  beliefsim validate out/q1            # a record's scenario.toml\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_options(v, filter_option=False)
    _set_option(v)

    sub.add_parser(
        "presets",
        help="list the shipped scenarios",
        description="List the presets, one line each.",
        epilog="examples:\n  beliefsim presets\n  beliefsim run q2b --seed 7 --out out/q2b\n"
        "  beliefsim run q2b --set steps=200 --out out/q2b-short   # a preset, changed\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )

    mc = sub.add_parser(
        "mc",
        help="Monte Carlo: many seeded runs, NEES/NIS/RMSE statistics and a verdict",
        description="Run N seeded runs of a scenario with the batched engine and judge whether "
        "the filter is consistent. Writes scenario.toml, summary.json and results.npz "
        "(arrays named in the README).",
        epilog=EXAMPLES_MC,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_options(mc)
    mc.add_argument("--runs", type=int, default=1000, help="number of runs (default 1000)")
    mc.add_argument("--seed", type=int, help="the batch's seed (default: the scenario's)")
    mc.add_argument("--out", help="output directory (default: out/mc-<scenario name>)")
    mc.add_argument(
        "--filters", help="compare filters: comma-separated names, one record each in OUT/<name>"
    )
    _set_option(mc)
    mc.add_argument("--workers", type=int, default=1, help="local processes (default 1)")
    mc.add_argument("--dask", metavar="ADDRESS", help="a Dask scheduler to send chunks to")
    mc.add_argument(
        "--chunk",
        type=int,
        default=None,
        help="runs per unit of work, rounded up to whole blocks of 1024 (default 4096)",
    )
    mc.add_argument(
        "--keep-runs", action="store_true", help="also keep every run's NEES/NIS per step"
    )
    mc.add_argument(
        "--engine",
        default="auto",
        help="auto (default: compiled when numba is installed), numba or numpy",
    )
    mc.add_argument("--quiet", action="store_true", help="no progress bar")

    pl = sub.add_parser(
        "plot",
        help="figures of one or several run records (same truth overlays)",
        description="Draw the figures of run records: trajectory and measurements, predicted "
        "trajectory, covariance ellipses, errors with 3-sigma bands, trace(P) and ellipse "
        "area, NEES and NIS with their chi-square bands.",
        epilog="examples:\n  beliefsim plot out/q2b --out figs/\n"
        "  beliefsim plot out/q2b out/q2b-mistuned --out figs/cmp --format svg\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    pl.add_argument("records", nargs="+", help="run record directories (same scenario and seed)")
    pl.add_argument("--out", help="directory for the figures (default: <first record>/figures)")
    pl.add_argument("--format", default="png", help="png (default), svg or pdf")
    pl.add_argument(
        "--scale", type=float, default=1.0, help="exaggerate the ellipse axes (shown in the title)"
    )

    rp = sub.add_parser(
        "report",
        help="an HTML report (figures embedded) and Markdown beside it",
        description="Report on run records (one, or several over the same truth, side by side) "
        "or on a Monte Carlo record: the scenario, the summary numbers, what every update does, "
        "the steady state (linear scenarios), the figures and the consistency verdict.",
        epilog="examples:\n  beliefsim report out/q1 --out out/q1/report.html\n"
        "  beliefsim report out/q2b out/q2b-mistuned --out cmp.html\n"
        "  beliefsim report out/mc-q2b --out out/mc-q2b/report.html\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    an = sub.add_parser(
        "animate",
        help="play run records in a pygame window, or export them to GIF/MP4",
        description="Animate ground truth against the estimate(s) with covariance ellipses. "
        "Several records over the same truth play together, one colour each.",
        epilog="examples:\n  beliefsim animate out/q2b\n"
        "  beliefsim animate out/q2b --save q2b.gif\n"
        "  beliefsim animate out/q2b --save q2b.mp4 --fps 30 --speed 4\n"
        "  beliefsim animate out/q2b out/q2b-mistuned\n\n"
        "keys: space pause, right/left one event, +/- speed, 1-9 layers (1 truth, 2 estimate,\n"
        "3 measurements, 4 ellipse, 5 trail, 6 grid, 7 HUD, 8 legend, 9 particles),\n"
        "r restart, s screenshot, q/Esc quit\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    an.add_argument("records", nargs="+", help="run record directories (same scenario and seed)")
    _animation_options(an)

    cp = sub.add_parser(
        "compare",
        help="run several filters on the same truth and measurements, side by side",
        description="Run every named filter on one simulated truth (same seed): one run record "
        "per filter under OUT/<filter>/, a table (compare.json, compare.md) with RMSE, mean "
        "NEES, mean NIS and time per step, and overlaid figures in OUT/figures/.",
        epilog="examples:\n  beliefsim compare q2b --filters ekf,ukf,pf --seed 3 --out out/cmp\n"
        "  beliefsim animate out/cmp/ekf out/cmp/ukf out/cmp/pf\n"
        "  beliefsim report out/cmp/ekf out/cmp/ukf out/cmp/pf --out out/cmp/report.html\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_options(cp, filter_option=False)
    cp.add_argument("--filters", required=True, help="comma-separated filter names")
    cp.add_argument("--seed", type=int, help="the run's seed (default: the scenario's)")
    cp.add_argument("--out", help="output directory (default: out/compare-<scenario name>)")
    _set_option(cp)

    dr = sub.add_parser(
        "drive",
        help="drive the robot with the keyboard; truth and filter run live, saved as a record",
        description="Steer with the arrow keys (up/down: faster/slower, left/right: turn, "
        "space: the scenario's controls); Esc ends the session and saves it as a run record.",
        epilog="examples:\n  beliefsim drive q2b\n  beliefsim drive q2a --out out/my-drive\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_options(dr)
    dr.add_argument("--seed", type=int, help="the run's seed (default: the scenario's)")
    dr.add_argument("--out", help="output directory (default: out/drive-<scenario name>)")
    _set_option(dr)
    dr.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second")
    dr.add_argument("--size", default="1000x760", help="window size WxH")
    dr.add_argument("--keys", default="", help=argparse.SUPPRESS)
    dr.add_argument("--max-steps", type=int, default=None, help=argparse.SUPPRESS)

    rp.add_argument("records", nargs="+", help="run record or Monte Carlo record directories")
    rp.add_argument("--out", help="the HTML file (default: <first record>/report.html)")
    rp.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _cmd_report(args: argparse.Namespace) -> int:
    from beliefsim.report import write_report

    out = args.out or f"{args.records[0]}/report.html"
    for path in write_report(args.records, out, quiet=args.quiet):
        if path.suffix in (".html", ".md"):
            print(path)
    return 0


def _animation_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--save", metavar="FILE", help="export to FILE (.gif, .mp4; .png: last frame)")
    p.add_argument("--fps", type=float, default=15.0, help="frames per second of an export")
    p.add_argument(
        "--speed", type=float, default=None, help="simulated seconds per second (default 5)"
    )
    p.add_argument(
        "--exaggerate", type=float, default=1.0, help="scale the ellipse axes (shown in the legend)"
    )
    p.add_argument("--size", default="1000x760", help="window or frame size WxH (default 1000x760)")
    p.add_argument("--keys", default="", help=argparse.SUPPRESS)  # scripted session (tests, demos)
    p.add_argument("--screenshots", default=".", help="directory for [s] screenshots")
    p.add_argument("--quiet", action="store_true", help="no progress bar while encoding")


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

    from beliefsim.viz.scene import DEFAULT_SPEED, Scene, ViewState, require_pygame

    size = _parse_size(args.size)
    speed = DEFAULT_SPEED if args.speed is None else args.speed
    if not speed > 0:
        raise BeliefsimError(f"--speed: expected a positive number, got {speed}")
    require_pygame()
    scene = Scene(records, exaggerate=args.exaggerate, size=size)  # type: ignore[arg-type]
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
    from beliefsim.compare import compare

    names = _filters_arg(args.filters)
    out = compare(args.scenario, names, args.overrides, args.seed, args.out)
    print(f"-> {out}")
    return 0


def _cmd_drive(args: argparse.Namespace) -> int:
    import os

    from beliefsim.drive import drive
    from beliefsim.record.writer import check_writable, write_run
    from beliefsim.scenarios import load
    from beliefsim.viz.scene import require_pygame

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


def _cmd_plot(args: argparse.Namespace) -> int:
    from beliefsim.viz._mpl import FORMATS
    from beliefsim.viz.plots import render_all, write_figures

    if args.format not in FORMATS:
        raise BeliefsimError(f"--format: expected one of {', '.join(FORMATS)}, got {args.format!r}")
    if not args.scale > 0:
        raise BeliefsimError(f"--scale: expected a positive number, got {args.scale}")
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
    overrides = list(args.overrides)
    if args.filters:
        from beliefsim.compare import check_comparison, scenario_for, write_comparison
        from beliefsim.record.mc import write_mc
        from beliefsim.record.outputs import MONTE_CARLO

        names = _filters_arg(args.filters)
        scenarios = [scenario_for(args.scenario, overrides, args.seed, n) for n in names]
        base = scenarios[0]
        root = Path(args.out or f"out/mc-{base.name}")
        check_comparison(root, names, MONTE_CARLO)
        results = [_mc_batch(sc, args) for sc in scenarios]
        rows = [(name, r.summary()) for name, r in zip(names, results, strict=True)]
        lines = [
            f"# {base.name}: {args.runs} runs from seed {base.seed}",
            "",
            "| filter | verdict | time-avg NEES (n) | 95% interval | mean ANIS "
            "| RMSE position (m) |",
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
        table = {"scenario": base.name, "seed": base.seed, "runs": args.runs}
        write_comparison(root, {**table, "filters": dict(rows)}, lines)
        for name, result in zip(names, results, strict=True):
            _mc_said(result, write_mc(result, root / name, _mc_figures(result)))
        print("\n".join(lines[2:]))
        return 0
    from beliefsim.record.mc import write_mc
    from beliefsim.record.outputs import MONTE_CARLO, check_dir

    scenario = load(args.scenario, _overrides(args), seed=args.seed)
    out = args.out or f"out/mc-{scenario.name}"
    check_dir(Path(out), MONTE_CARLO)
    result = _mc_batch(scenario, args)
    _mc_said(result, write_mc(result, out, _mc_figures(result)))
    return 0


def _mc_batch(scenario: Scenario, args: argparse.Namespace) -> MonteCarloResult:
    from beliefsim.engine.driver import DEFAULT_CHUNK, monte_carlo
    from beliefsim.progress import Progress

    label = f"mc {scenario.name} {scenario.filter.type}"
    with Progress(args.runs, "runs", label=label, quiet=args.quiet) as bar:
        result = monte_carlo(
            scenario,
            args.runs,
            scenario.seed,
            chunk=DEFAULT_CHUNK if args.chunk is None else args.chunk,
            workers=args.workers,
            dask=args.dask,
            keep_runs=args.keep_runs,
            on_chunk=bar.advance,
            engine=args.engine,
        )
    return result


def _mc_figures(result: MonteCarloResult) -> dict[str, bytes]:
    from beliefsim.viz.mc_figures import mc_figures

    return mc_figures(result.scenario, result.arrays, result.verdict)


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


def _cmd_run(args: argparse.Namespace) -> int:
    from beliefsim.record.writer import write_run
    from beliefsim.scenarios import load
    from beliefsim.sim.runner import run

    scenario = load(args.scenario, _overrides(args), seed=args.seed)
    out = args.out or f"out/{scenario.name}"
    _warn_about(scenario)
    record = run(scenario)
    path = write_run(record, out)
    from beliefsim.record.summary import summarize

    s = summarize(record)
    parts = [f"rmse position {s['rmse_position_m']:.4g} m"]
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
    print("  " + ", ".join(parts))
    if s["updates_skipped"]:
        print(f"  {s['updates_skipped']} update(s) skipped: see {path}/summary.json")
    if s.get("smoother"):
        sm = s["smoother"]
        print(f"  smoothed (RTS, smoothed.csv): rmse position {sm['rmse_position_m']:.4g} m")
    if s.get("filter_notes"):
        print(f"  {len(s['filter_notes'])} filter note(s): see {path}/summary.json")
    if args.animate:
        ns = argparse.Namespace(save=None, fps=15.0, speed=None, exaggerate=1.0, size="1000x760",
                                keys="", screenshots=".", quiet=False)  # fmt: skip
        return _animate(_load_records([str(path)]), ns)
    return 0


def _describe(scenario: object) -> str:
    from beliefsim.scenarios import Scenario

    assert isinstance(scenario, Scenario)
    sensors = ", ".join(f"{s.type} every {s.every}" for s in scenario.sensors) or "no sensors"
    return (
        f"{scenario.motion.type} motion, {sensors}, {scenario.filter.type}, "
        f"{scenario.steps} steps of {scenario.dt:g} s"
    )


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
    for line in warnings_of(scenario):
        print(f"warning: {line}", file=sys.stderr)
    print(f"ok: {args.scenario}: {scenario.name}: {_describe(scenario)}")
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    from beliefsim.scenarios import load, preset_names

    names = preset_names()
    width = max(len(n) for n in names)
    for name in names:
        sc = load(name)
        print(f"{name:<{width}}  {sc.description}")
    return 0


COMMANDS = {
    "run": _cmd_run,
    "validate": _cmd_validate,
    "presets": _cmd_presets,
    "mc": _cmd_mc,
    "plot": _cmd_plot,
    "report": _cmd_report,
    "animate": _cmd_animate,
    "drive": _cmd_drive,
    "compare": _cmd_compare,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `beliefsim` console script; returns the exit code."""
    parser = _build_parser(only=_command_in(argv))
    args = parser.parse_args(argv)
    _log.use_cli_format(args.debug)
    try:
        return COMMANDS[args.command](args)
    except BeliefsimError as e:
        if args.debug:
            raise
        print(str(e).splitlines()[0] if str(e) else type(e).__name__, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("beliefsim: interrupted", file=sys.stderr)
        return 130

"""The `beliefsim` command line: its parser, one subcommand at a time.

Only the named command's parser is built (the others are listed without their
arguments): a few milliseconds off every start. Usage errors are one line,
exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from beliefsim._version import __version__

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
    "a preset (q1, q2a, q2b, slam: see `beliefsim presets`), a .toml file or a record directory "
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


class _Unused:
    """Stands in for the parser of a command this invocation does not run: its
    arguments are never added (building every command's parser costs a few ms of
    every start; ``beliefsim -h`` and an unknown command still build them all)."""

    def add_argument(self, *args: Any, **kwargs: Any) -> None:
        return None


#: The commands, in the order `beliefsim --help` lists them (cli.COMMANDS runs them).
COMMAND_NAMES = (
    "run",
    "validate",
    "show",
    "keys",
    "presets",
    "mc",
    "plot",
    "report",
    "animate",
    "drive",
    "compare",
    "import",
    "sweep",
    "compile",
    "completion",
    "export",
)


def _command_in(argv: Sequence[str] | None) -> str | None:
    """The command named on the command line, if it is one of ours."""
    words = list(sys.argv[1:] if argv is None else argv)
    for w in words:
        if not w.startswith("-"):
            return w if w in COMMAND_NAMES else None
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

    x = sub.add_parser(
        "export",
        help="write a run record for another tool (the Rerun viewer's .rrd)",
        description="Write a run record as a Rerun recording: the truth, the estimate and "
        "its 95% ellipses, the landmarks (SLAM: the map per report), NEES with its band "
        "and NIS, on the timelines step and time. Open it with `rerun FILE` "
        "(pip install 'beliefsim[rerun]').",
        epilog="examples:\n  beliefsim export out/q2b --rrd out/q2b.rrd\n  rerun out/q2b.rrd\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    x.add_argument("record", help="a run record directory")
    x.add_argument("--rrd", required=True, help="the .rrd file to write")

    k = sub.add_parser(
        "keys",
        help="list every key of a scenario file, its default and its meaning",
        description="List the keys of a scenario file's tables, each with its default (or "
        "'required') and its meaning, for every motion and sensor kind and every filter: "
        "the declarations the parser checks files against.",
        epilog="examples:\n  beliefsim keys\n  beliefsim keys sensors\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    k.add_argument("table", nargs="?", choices=("top", "motion", "sensors", "initial",
                   "control", "filter", "data"), help="one table only")  # fmt: skip

    c = sub.add_parser(
        "completion",
        help="print the shell's tab completion for beliefsim",
        description="Print a tab-completion script for your shell, generated from this "
        "command line (every command and option; scenario and record arguments complete "
        "as paths).",
        epilog="examples:\n  beliefsim completion bash > ~/.local/share/bash-completion/"
        "completions/beliefsim\n  beliefsim completion zsh > ~/.zfunc/_beliefsim\n"
        "  source <(beliefsim completion bash)      # this shell only\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    c.add_argument("shell", choices=("bash", "zsh", "tcsh"), help="the shell")

    sh = sub.add_parser(
        "show",
        help="print a scenario resolved, as the TOML that run accepts",
        description="Print the scenario resolved (every parameter, defaults filled in, "
        "--set applied) as a scenario file: save it, edit it, run it. A data run's files "
        "are named by absolute paths, so the file runs from anywhere.",
        epilog="examples:\n  beliefsim show q2b > my-q2b.toml\n"
        "  beliefsim show q2b --filter ukf --set filter.process_noise_scale=4\n"
        "  beliefsim show out/q1            # a record's scenario\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_options(sh)
    sh.add_argument("--seed", type=int, help="the scenario's seed")
    _set_option(sh)

    sub.add_parser(
        "presets",
        help="list the shipped scenarios",
        description="List the presets, one line each.",
        epilog="examples:\n  beliefsim presets\n  beliefsim run q2b --seed 7 --out out/q2b\n"
        "  beliefsim run q2b --set steps=200 --out out/q2b-short   # a preset, changed\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )

    sub.add_parser(
        "compile",
        help="build the compiled Monte Carlo engine once (numba, one to two minutes)",
        description="Compile the kernels of the compiled Monte Carlo engine (the `fast` "
        "extra) into numba's cache on disk. `mc --engine auto` runs a big batch on them "
        "only once they are built, so a first batch never waits for a compile; after this "
        "command it does (`make demo` runs it last).",
        epilog="examples:\n  beliefsim compile\n  beliefsim mc q2b --runs 100000 --seed 0\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )

    mc = sub.add_parser(
        "mc",
        help="Monte Carlo: many seeded runs, NEES/NIS/RMSE statistics and a verdict",
        description="Run N seeded runs of a scenario with the batched engine and judge whether "
        "the filter is consistent. Writes scenario.toml, summary.json and results.npz "
        "(arrays named in docs/reference/run-record.md).",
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
        help="auto (default: the compiled engine for a batch of at least 2e7 run-steps "
        "once `beliefsim compile` has built it, else numpy), numba or numpy",
    )
    mc.add_argument("--quiet", action="store_true", help="no progress bar")

    pl = sub.add_parser(
        "plot",
        help="figures of one or several run records (same truth overlays)",
        description="Draw the figures of run records: trajectory and measurements, predicted "
        "trajectory, covariance ellipses, errors with 3-sigma bands, trace(P) and ellipse "
        "area, NEES and NIS with their chi-square bands. Given two or more Monte Carlo "
        "records of one time axis, each batch's ANEES on its band, side by side (anees, and "
        "anees-map for SLAM).",
        epilog="examples:\n  beliefsim plot out/q2b --out figs/\n"
        "  beliefsim plot out/q2b out/q2b-mistuned --out figs/cmp --format svg\n"
        "  beliefsim plot out/mc-slam out/mc-slam-first-estimates --out figs/slam\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    pl.add_argument("records", nargs="+", help="run record directories (same scenario and "
                    "seed), or two or more Monte Carlo record directories")  # fmt: skip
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

    sw = sub.add_parser(
        "sweep",
        help="a grid of settings, a Monte Carlo batch per cell: which Q and R are consistent",
        description="Each cell of the product of the --grid options (times the filters) is a "
        "Monte Carlo batch with the same seed, equal to `beliefsim mc` with those --set values; "
        "DIR gets sweep.csv, summary.json, a heatmap (two keys) or lines (one key) of ANEES, and "
        "each cell's Monte Carlo record in DIR/cells/.",
        epilog="examples:\n  beliefsim sweep q2b --grid filter.process_noise_scale=0.5,1,2,4 "
        "--runs 1000 --out out/sweep-q2b\n"
        "  beliefsim sweep q1 --grid filter.process_noise_scale=0.1,1,10 "
        "--grid filter.measurement_noise_scale=0.1,1 --filters kf --runs 256 --workers 2 "
        "--out out/sweep-q1\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_options(sw)
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a key --set takes and its values (TOML); repeat for a product",
    )
    sw.add_argument("--filters", help="comma-separated filter names (default: the scenario's)")
    sw.add_argument("--runs", type=int, required=True, help="runs per cell")
    sw.add_argument("--seed", type=int, help="every cell's batch seed (default: the scenario's)")
    sw.add_argument("--out", help="output directory (default: out/sweep-<scenario name>)")
    sw.add_argument("--workers", type=int, default=1, help="cells in parallel processes")
    sw.add_argument("--dask", metavar="ADDRESS", help="run the cells on a Dask scheduler")
    sw.add_argument("--resume", action="store_true", help="keep the cells already written")
    sw.add_argument("--engine", default="auto", help="auto, numba or numpy (as mc)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    _set_option(sw)

    im = sub.add_parser(
        "import",
        help="convert a recorded data set into a data-run scenario (CMU Plaza range-only, "
        "Victoria Park)",
        description="Write DIR/scenario.toml and the CSV files of a data run (SPEC, "
        "'Recorded data') from a data set's own files; `beliefsim run DIR` is the experiment.",
        epilog="examples:\n  beliefsim import plaza Plaza2_.mat --out plaza2\n"
        "  beliefsim run plaza2 --out out/plaza2\n"
        "  beliefsim import victoria victoria_park.txt --out vp\n"
        "  beliefsim run vp --out out/vp            (the trees' ids known)\n"
        "  beliefsim run vp/hidden-ids.toml --out out/vp-hidden\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    im.add_argument("format", choices=["plaza", "victoria"], help="the data set's format")
    im.add_argument(
        "file",
        help="the data set's file (Plaza: the .mat, e.g. Plaza2_.mat; Victoria Park: gtsam's "
        "victoria_park.txt)",
    )
    im.add_argument("--out", required=True, help="the directory to write")

    rp.add_argument("records", nargs="+", help="run record or Monte Carlo record directories")
    rp.add_argument("--out", help="the HTML file (default: <first record>/report.html)")
    rp.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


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

"""The `beliefsim` command: parses, calls the library, maps errors to exit codes.

Exit codes: 0 success; 2 bad input (one line on stderr naming the problem, no
traceback unless --debug; an error raised inside a user's model shows the traceback
of the user's own code only); 130 interrupted. No output is left behind on failure.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from beliefsim import _log
from beliefsim.cli.commands import (
    _cmd_animate,
    _cmd_compare,
    _cmd_compile,
    _cmd_completion,
    _cmd_drive,
    _cmd_export,
    _cmd_import,
    _cmd_keys,
    _cmd_mc,
    _cmd_plot,
    _cmd_presets,
    _cmd_report,
    _cmd_run,
    _cmd_show,
    _cmd_sweep,
    _cmd_validate,
)
from beliefsim.cli.parser import _build_parser, _command_in
from beliefsim.errors import BeliefsimError

COMMANDS = {
    "run": _cmd_run,
    "validate": _cmd_validate,
    "show": _cmd_show,
    "keys": _cmd_keys,
    "presets": _cmd_presets,
    "mc": _cmd_mc,
    "plot": _cmd_plot,
    "report": _cmd_report,
    "animate": _cmd_animate,
    "drive": _cmd_drive,
    "compare": _cmd_compare,
    "import": _cmd_import,
    "sweep": _cmd_sweep,
    "compile": _cmd_compile,
    "completion": _cmd_completion,
    "export": _cmd_export,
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
    except Exception as e:  # raised in a user's model: their frames, not ours
        from beliefsim.scenarios.usercode import render, user_frames

        if args.debug or not user_frames(e):
            raise
        print(render(e), end="", file=sys.stderr)
        return 2

"""Logging, imported only when something is logged (``logging`` costs ~6 ms at start-up).

The CLI asks for its format with ``use_cli_format``; the first ``get`` then sets it up,
so a run that logs nothing never imports ``logging``.
"""

from __future__ import annotations

from typing import Any

_CLI_LEVEL: int | None = None  # logging.WARNING (30) or DEBUG (10) once the CLI has asked


def use_cli_format(debug: bool) -> None:
    """Warnings (and with ``debug`` everything) to stderr as ``beliefsim: LEVEL: msg``."""
    global _CLI_LEVEL
    _CLI_LEVEL = 10 if debug else 30
    if debug:
        get("beliefsim")


def get(name: str) -> Any:
    """logging.getLogger(name), configured for the CLI when it asked."""
    import logging

    if _CLI_LEVEL is not None and not logging.getLogger().handlers:
        logging.basicConfig(level=_CLI_LEVEL, format="beliefsim: %(levelname)s: %(message)s")
    return logging.getLogger(name)

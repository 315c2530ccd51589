"""A small progress bar on stderr for long work (Monte Carlo batches, encoding).

On a terminal it redraws one line (at most ten times a second); elsewhere (a
log, CI) it prints a line at each tenth of the work, so logs stay short.
``quiet`` silences it (tests, library use).
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``with Progress(total, "runs") as p: p.advance(k)``."""

    def __init__(
        self,
        total: int,
        unit: str,
        label: str = "",
        quiet: bool = False,
        stream: TextIO | None = None,
    ) -> None:
        self.total = max(int(total), 1)
        self.unit = unit
        self.label = label
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self._t0 = time.perf_counter()
        self._last_draw = 0.0
        self._last_tenth = -1
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.quiet and exc[0] is None:
            self._draw(final=True)

    def advance(self, k: int = 1) -> None:
        self.done = min(self.total, self.done + k)
        if self.quiet:
            return
        now = time.perf_counter()
        if self._tty:
            if now - self._last_draw >= 0.1 or self.done == self.total:
                self._last_draw = now
                self._draw()
        else:
            tenth = (10 * self.done) // self.total
            if tenth > self._last_tenth and self.done < self.total:
                self._last_tenth = tenth
                self._draw()

    def _line(self) -> str:
        el = time.perf_counter() - self._t0
        frac = self.done / self.total
        width = 28
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        rate = self.done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else 0.0
        head = f"{self.label} " if self.label else ""
        return (
            f"{head}[{bar}] {self.done}/{self.total} {self.unit} {100 * frac:5.1f}% "
            f"{el:6.1f}s elapsed, {eta:6.1f}s left"
        )

    def _draw(self, final: bool = False) -> None:
        if self._tty:
            end = "\n" if final else ""
            self.stream.write("\r" + self._line() + end)
        elif final or self.done < self.total:
            self.stream.write(self._line() + "\n")
        self.stream.flush()

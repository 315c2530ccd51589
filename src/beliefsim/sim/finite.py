"""The guard that keeps inf and NaN out of every record (docs/reference/run-record.md,
"numerical trouble").

Huge but finite inputs (a dt of 1e300, wheel rates or a wheel radius near the
largest double, an unstable A over many steps) overflow. The simulation and the
filter are checked once, over whole arrays, after they run (no cost per step);
the first step that left the finite numbers is named in a one-line
NumericalError and nothing is written.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from beliefsim.errors import NumericalError

_HINT = "inputs too large for doubles (dt, controls, wheel radius) or an unstable model"


def require_finite(
    values: NDArray[np.float64],
    steps: NDArray[np.int64],
    what: str,
    names: Sequence[str],
    allow_nan: bool = False,
) -> None:
    """NumericalError naming the first row of ``values`` (n rows x len(names)) that is not
    finite: its step (``steps[row]``), ``what`` and the column's name.

    ``allow_nan``: cells that are NaN by design (a NIS off update rows) pass; inf does not.
    """
    if values.size == 0:
        return
    flat = values.reshape(len(values), -1)
    bad = np.isinf(flat) if allow_nan else ~np.isfinite(flat)
    if not bad.any():
        return
    row, col = np.argwhere(bad)[0]
    name = names[col] if col < len(names) else str(col)
    raise NumericalError(
        f"step {int(steps[row])}: {what} {name} left the finite numbers "
        f"(got {float(flat[row, col])!r}): {_HINT}"
    )


def step_failed(k: int, what: str, err: Exception) -> Exception:
    """The error for an arithmetic failure inside step ``k`` (a math domain error, an
    overflow, a singular matrix the filter could not skip); ``err`` itself when it was
    raised in a user's model (theirs to see, with their own frames)."""
    from beliefsim.scenarios.usercode import user_frames

    if user_frames(err):
        return err
    return NumericalError(f"step {k}: {what} failed ({err}): {_HINT}")

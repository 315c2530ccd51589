"""Straight-line forms of the entry-wise formulas, generated from them (the compiled
kernels' copy of the maths, written by a program instead of by hand).

An entry-wise formula of ``beliefsim.entries`` (``kalman_update``) is run once on
symbols: each arithmetic operation, comparison, ``np.where``, ``np.sqrt`` and
``np.logical_and`` it performs is recorded, and the outputs' operations are
written out as a Python function of scalars, in the order the formula performs
them. The result is a *form*, a factory taking ``pick(c, a, b)`` (a where c else b),
``sqrt`` and ``wrap`` and returning the function: the kernels wrap it for numba
(``engine._vmath``), so the lanes run the same operations as the numpy batch, in the
same order. This is the one way a formula reaches the compiled lanes (decision 0025):
the Kalman update, range/bearing's h and H, the n = 3 NEES and the differential
drive's prior are each written once, as the function the one run and the numpy batch
call, and traced here.

``python -m beliefsim.engine._trace`` rewrites ``engine/_forms.py``; a test holds the
committed file to what this module generates, so the two cannot drift apart.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from beliefsim import entries as en
from beliefsim.models.motion import diff_drive_prior

FORMS_FILE = Path(__file__).with_name("_forms.py")


class Tape:
    """The operations performed on symbols, in order: lines ``name = expression``."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str, tuple[str, ...]]] = []  # (name, expr, operands)

    def new(self, expr: str, operands: tuple[str, ...]) -> Sym:
        name = f"t{len(self.lines)}"
        self.lines.append((name, expr, operands))
        return Sym(self, name)


def _name(v: Any) -> str:
    if isinstance(v, Sym):
        return v.name
    if isinstance(v, bool | np.bool_):
        return "True" if v else "False"
    return repr(float(v))


def _operands(*vs: Any) -> tuple[str, ...]:
    return tuple(v.name for v in vs if isinstance(v, Sym))


class Sym:
    """A scalar whose operations are recorded on a tape."""

    __array_priority__ = 1000

    def __init__(self, tape: Tape, name: str) -> None:
        self.tape = tape
        self.name = name

    def _op(self, fmt: str, *vs: Any) -> Sym:
        return self.tape.new(fmt.format(*(_name(v) for v in vs)), _operands(*vs))

    def __add__(self, o: Any) -> Sym:
        return self._op("{} + {}", self, o)

    def __radd__(self, o: Any) -> Sym:
        return self._op("{} + {}", o, self)

    def __sub__(self, o: Any) -> Sym:
        return self._op("{} - {}", self, o)

    def __rsub__(self, o: Any) -> Sym:
        return self._op("{} - {}", o, self)

    def __mul__(self, o: Any) -> Sym:
        return self._op("{} * {}", self, o)

    def __rmul__(self, o: Any) -> Sym:
        return self._op("{} * {}", o, self)

    def __truediv__(self, o: Any) -> Sym:
        return self._op("{} / {}", self, o)

    def __rtruediv__(self, o: Any) -> Sym:
        return self._op("{} / {}", o, self)

    def __neg__(self) -> Sym:
        return self._op("-{}", self)

    def __gt__(self, o: Any) -> Sym:
        return self._op("{} > {}", self, o)

    def __lt__(self, o: Any) -> Sym:
        return self._op("{} < {}", self, o)

    def __and__(self, o: Any) -> Sym:
        return self._op("{} & {}", self, o)

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kw: Any) -> Sym:
        if method == "__call__" and ufunc is np.sqrt:
            return self._op("sqrt({})", *inputs)
        if method == "__call__" and ufunc is np.logical_and:
            return self._op("{} & {}", *inputs)
        if method == "__call__" and ufunc is np.hypot:
            return self._op("hypot({}, {})", *inputs)
        if method == "__call__" and ufunc is np.arctan2:
            return self._op("atan2({}, {})", *inputs)
        if method == "__call__" and ufunc is np.maximum:
            return self._op("biggest({}, {})", *inputs)
        raise TypeError(f"_trace: {ufunc.__name__} is not traced")

    def __array_function__(self, func: Any, types: Any, args: Any, kwargs: Any) -> Sym:
        if func is np.where:
            return self._op("pick({}, {}, {})", *args)
        raise TypeError(f"_trace: {func.__name__} is not traced")


def _item(v: Any) -> Any:
    """A symbol a model put through np.asarray (a 0-d object array) taken back out."""
    return v.item() if isinstance(v, np.ndarray) and v.dtype == object else v


def _wrap(v: Any) -> Any:
    v = _item(v)
    return v._op("wrap({})", v) if isinstance(v, Sym) else v


def form_source(
    name: str,
    doc: str,
    inputs: Sequence[str],
    outputs: Callable[[dict[str, Any]], Sequence[Any]],
    maths: Sequence[str] = ("pick", "sqrt", "wrap"),
) -> str:
    """The source of ``<name>_form(*maths)``: ``outputs`` run on symbols named
    ``inputs``, the operations the outputs need written out in the order performed."""
    tape = Tape()
    syms = {s: Sym(tape, s) for s in inputs}
    outs = [_item(o) for o in outputs(syms)]
    needed = {o.name for o in outs if isinstance(o, Sym)}
    for line, _, operands in reversed(tape.lines):
        if line in needed:
            needed.update(operands)
    body = [f"        {n} = {e}" for n, e, _ in tape.lines if n in needed]
    return "\n".join(
        [
            f"def {name}_form({', '.join(f'{m}: Any' for m in maths)}) -> Any:",
            f'    """{doc}"""',
            "",
            f"    def {name}(  # type: ignore[no-untyped-def]",
            *(f"        {a}," for a in inputs),
            "    ):",
            *body,
            "        return (",
            *(f"            {_name(o)}," for o in outs),
            "        )",
            "",
            f"    return {name}",
        ]
    )


def _kalman_update_3x2(s: dict[str, Any]) -> list[Any]:
    mean = [s["m0"], s["m1"], s["m2"]]
    p00, p01, p02, p11, p12, p22 = (s[k] for k in ("p00", "p01", "p02", "p11", "p12", "p22"))
    P = [[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]]
    H = [[s["h00"], s["h01"], s["h02"]], [s["h10"], s["h11"], s["h12"]]]
    R = [[s["r00"], s["r01"]], [s["r10"], s["r11"]]]
    out_mean, out_P, nis, ok = en.kalman_update(
        mean, P, [s["nu0"], s["nu1"]], H, R, s["usable"], (False, False, True), _wrap
    )
    upper = [out_P[0][0], out_P[0][1], out_P[0][2], out_P[1][1], out_P[1][2], out_P[2][2]]
    return [*out_mean, *upper, nis, ok]


def _range_bearing(s: dict[str, Any]) -> list[Any]:
    """RangeBearing's entry forms (h, H, where it is singular) at a state (x, y, theta)
    and a landmark (mx, my) that are symbols; its module's wrap traced."""
    from unittest import mock

    from beliefsim.models import sensors

    x = [s["x"], s["y"], s["theta"]]
    mx, my = s["mx"], s["my"]
    me = sensors.RangeBearing(np.zeros(2), np.eye(2))  # h_of and H_of read no field
    with mock.patch.object(sensors, "wrap", _wrap):
        h = me.h_of(x, mx, my)
        H = me.H_of(x, mx, my)
        singular = sensors.singular_of(x, mx, my)
    return [*h, *H[0], *H[1], singular]


LDL3_INPUTS = ["p00", "p01", "p02", "p11", "p12", "p22", "e0", "e1", "e2", "rtol"]

DD_PRIOR_INPUTS = [
    *("x", "y", "th", "c", "s"),
    *("p00", "p01", "p02", "p11", "p12", "p22"),
    *("T", "vs", "om", "sv", "svw", "sw"),
]

KALMAN_UPDATE_3X2_INPUTS = [
    "m0",
    "m1",
    "m2",
    "p00",
    "p01",
    "p02",
    "p11",
    "p12",
    "p22",
    "nu0",
    "nu1",
    "h00",
    "h01",
    "h02",
    "h10",
    "h11",
    "h12",
    "r00",
    "r01",
    "r10",
    "r11",
    "usable",
]

HEADER = '''"""Generated by ``python -m beliefsim.engine._trace`` from ``beliefsim.entries`` and
``beliefsim.models``: do not edit (tests/test_engine.py holds this file to what the
generator writes).

Straight-line forms of the batched formulas for the compiled lanes; each is a factory
taking its maths (``pick(c, a, b)``, ``sqrt``, ``wrap``, ...; ``engine._vmath`` passes
numba's).
"""

from __future__ import annotations

from typing import Any

'''


def generate() -> str:
    """The text of ``engine/_forms.py``."""
    update = form_source(
        "kalman_update_3x2",
        "entries.kalman_update for n = 3 (heading last, wrapped), m = 2. Returns the\n"
        "    posterior mean, P's upper triangle (p00 p01 p02 p11 p12 p22), the NIS and ok\n"
        "    (usable and S positive definite); where not ok, the prior.",
        KALMAN_UPDATE_3X2_INPUTS,
        _kalman_update_3x2,
    )
    rb = form_source(
        "range_bearing",
        "models.sensors.RangeBearing's h_entries, H_entries and singular_entries at a\n"
        "    state (x, y, theta) and a landmark (mx, my): (range, bearing, H row 0, H row 1,\n"
        "    singular). Its maths: hypot, atan2, wrap of the caller's.",
        ["mx", "my", "x", "y", "theta"],
        _range_bearing,
        ("pick", "sqrt", "wrap", "hypot", "atan2"),
    )
    ldl3 = form_source(
        "ldl3",
        "entries.ldl3: the n = 3 NEES e^T P^-1 e by P = L D L^T, and ok (every pivot\n"
        "    above rtol times the largest diagonal entry). Its maths: pick, biggest.",
        LDL3_INPUTS,
        lambda s: list(en.ldl3(*(s[k] for k in LDL3_INPUTS))),
        ("pick", "biggest"),
    )
    prior = form_source(
        "dd_prior",
        "models.motion.diff_drive_prior: the differential drive's EKF prior (the mean,\n"
        "    heading not wrapped, and the prior's upper triangle). No maths of its own.",
        DD_PRIOR_INPUTS,
        lambda s: list(diff_drive_prior(*(s[k] for k in DD_PRIOR_INPUTS))),
        (),
    )
    forms = (update, rb, ldl3, prior)
    return HEADER + "\n" + "\n\n\n".join(forms) + "\n"


def main() -> int:
    FORMS_FILE.write_text(generate(), encoding="utf-8")
    print(f"wrote {FORMS_FILE}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""``[data]``: recorded controls, measurements and truth read from CSV files (SPEC).

controls.csv      t, then the motion model's inputs: row i is the input over (t_(i-1), t_i]
measurements.csv  t, sensor, landmark, then measurement components by name (empty cells
                  for components of other sensors)
truth.csv         t, then the state names (optional)

Every problem is one DataError naming the file, the line and the column: a time going
backwards, an unknown sensor or landmark index, a missing column, a non-number.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.angles import wrap
from beliefsim.errors import BeliefsimError

Array = NDArray[np.float64]

#: The names a run record gives the data files it carries (``record/outputs.py``).
FILES = {"controls": "controls.csv", "measurements": "measurements.csv", "truth": "truth.csv"}


@dataclass(frozen=True)
class Inline:
    """A data file given as its bytes, not a path (``beliefsim.build_scenario``'s arrays):
    read as a file would be; a run record carries it under its FILES name."""

    name: str  # what messages call it: "controls (given as arrays)"
    data: bytes


def _data_keys() -> Any:
    from beliefsim.scenarios.keys import Key

    return (
        Key("controls", "controls.csv: t, then the motion's inputs (one predict per row)"),
        Key("measurements", "measurements.csv: t, sensor, landmark, then components by name"),
        Key("truth", "truth.csv: t, then the state names", None, "none: no errors, no NEES"),
    )


#: ``[data]``'s keys (file names relative to the scenario file)
DATA_KEYS = _data_keys()


def csv_bytes(header: list[str], rows: list[list[str]]) -> bytes:
    """A data file as an import writes it: a header line, then one line per row (LF)."""
    lines = [",".join(header), *(",".join(r) for r in rows)]
    return ("\n".join(lines) + "\n").encode("utf-8")


class DataError(BeliefsimError):
    """A data file that cannot be used: ``file: line L, column C (name): expected ..., got ...``."""


@dataclass(frozen=True, eq=False)
class DataSpec:
    """The files of a data run (as written in the scenario) and what they hold."""

    paths: dict[str, Any]  # each file's name as the scenario gives it (or an Inline)
    root: Path
    t0: float
    controls_t: Array  # (K,)
    controls_u: Array  # (K, nu)
    meas_t: Array  # (M,)
    meas_sensor: NDArray[np.int64]  # (M,)
    meas_landmark: NDArray[np.int64]  # (M,) -1 for a linear sensor
    meas_z: Array  # (M, len(measurement names)), NaN where a component is not the sensor's
    truth_t: Array | None = None  # (T,)
    truth_x: Array | None = None  # (T, n)
    raw: dict[str, bytes] = field(default_factory=dict)  # each file's bytes, as read

    def to_dict(self) -> dict[str, Any]:
        return dict(self.paths)

    def carried(self) -> DataSpec:
        """This data as a run record carries it: its files under the FILES names."""
        from dataclasses import replace

        return replace(self, paths={k: FILES[k] for k in self.paths})

    def files(self) -> dict[str, bytes]:
        """The bytes a run record writes for it: each file as it was read."""
        return {FILES[k]: self.raw[k] for k in self.paths}

    @property
    def steps(self) -> int:
        return len(self.controls_t)


class Rows(list[list[str]]):
    """A CSV file's rows (comments and blank lines left out), with ``line[i]``: the line
    of the file row i starts on, for messages that name it."""

    def __init__(self, rows: list[list[str]], line: list[int]) -> None:
        super().__init__(rows)
        self.line = line


def _read(root: Path, name: str, rel: Any, where: str) -> tuple[bytes, Rows, str]:
    """A CSV file as people save it: UTF-8 with or without a byte-order mark (as a
    spreadsheet writes it), LF or CRLF line ends, blank lines and ``#`` comment lines
    anywhere (left out as text, the other rows keep their line numbers). A row is one
    line (these files hold numbers: no quoted line breaks)."""
    if isinstance(rel, Inline):
        path: Path | str = rel.name
        data = rel.data
    elif not isinstance(rel, str) or not rel:
        raise DataError(f"{where}: expected a file name (a string), got {rel!r}")
    else:
        path = root / rel
        try:
            data = path.read_bytes()
        except OSError as e:
            raise DataError(f"{path}: cannot read the {name} file: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise DataError(f"{path}: expected a UTF-8 CSV file, got undecodable bytes") from None
    rows, lines = [], []
    for i, raw_line in enumerate(text.splitlines(), start=1):
        bare = raw_line.strip()
        if not bare or bare.startswith("#"):  # dropped as text: a quote in a comment is text
            continue
        r = next(csv.reader([raw_line]))
        if any(c.strip() for c in r):
            rows.append(r)
            lines.append(i)
    if not rows:
        raise DataError(f"{path}: empty file, expected a header line")
    return data, Rows(rows, lines), str(path)


#: The largest magnitude a truth value may have: an error against it is squared (RMSE,
#: NEES), and the square of anything larger leaves the doubles.
TRUTH_BOUND = 1e150


def _number(
    cell: str,
    path: str,
    line: int,
    col: int,
    name: str,
    empty_ok: bool = False,
    bound: float = math.inf,
) -> float:
    where = f"{path}: line {line}, column {col} ({name})"
    if cell.strip() == "":
        if empty_ok:
            return math.nan
        raise DataError(f"{where}: expected a number, got an empty cell")
    try:
        x = float(cell)
    except ValueError:
        raise DataError(f"{where}: expected a number, got {cell!r}") from None
    if not math.isfinite(x):
        raise DataError(f"{where}: expected a finite number, got {cell!r}")
    if abs(x) > bound:
        raise DataError(f"{where}: expected a number within +-{bound:g} (its error is "
                        f"squared), got {cell!r}")  # fmt: skip
    return x


def _header(rows: Rows, path: str, want: list[str], extra_ok: bool) -> list[str]:
    header = [h.strip() for h in rows[0]]
    at = rows.line[0]
    for name in want:
        if name not in header:
            raise DataError(
                f"{path}: line {at}: missing column {name!r} (expected {', '.join(want)}), "
                f"got {', '.join(header)}"
            )
    if not extra_ok:
        unknown = [h for h in header if h not in want]
        if unknown:
            raise DataError(f"{path}: line {at}: unknown column {unknown[0]!r} (expected "
                            f"{', '.join(want)})")  # fmt: skip
    return header


def _times(t: list[float], path: str, lines: list[int], after: float, what: str) -> None:
    prev = after
    for ti, line in zip(t, lines, strict=True):
        if ti < prev or (what == "controls" and ti == prev):
            raise DataError(
                f"{path}: line {line}, column 1 (t): expected a time after {prev!r} "
                f"({what} in time order), got {ti!r}"
            )
        prev = ti


def _columns(rows: Rows, path: str, want: list[str], what: str, bound: float) -> Array:
    """The columns ``want`` (a header of exactly these, in any order) of a file with at
    least one row, as numbers (N, len(want)); values but the first (t) within ``bound``."""
    header = _header(rows, path, want, extra_ok=False)
    cols = [header.index(c) for c in want]
    body = rows[1:]
    if not body:
        raise DataError(f"{path}: expected at least one {what} row after the header")
    vals = np.empty((len(body), len(cols)))
    for r, row in enumerate(body):
        line = rows.line[r + 1]
        if len(row) != len(header):
            raise DataError(f"{path}: line {line}: expected {len(header)} fields, got {len(row)}")
        for c, ci in enumerate(cols):
            vals[r, c] = _number(row[ci], path, line, ci + 1, header[ci],
                                 bound=math.inf if c == 0 else bound)  # fmt: skip
    return vals


def read_segments(rel: Any, root: Path, inputs: tuple[str, ...]) -> list[dict[str, float]]:
    """``control.segments_file``: rows of t and every input, as segment tables."""
    _, rows, path = _read(root, "segments", rel, "control.segments_file")
    header = _header(rows, path, ["t", *inputs], extra_ok=False)
    out = []
    for r, row in enumerate(rows[1:]):
        line = rows.line[r + 1]
        if len(row) != len(header):
            raise DataError(f"{path}: line {line}: expected {len(header)} fields, got {len(row)}")
        out.append(
            {
                h: _number(cell, path, line, c + 1, h)
                for c, (h, cell) in enumerate(zip(header, row, strict=True))
            }
        )
    times = [seg["t"] for seg in out]
    _times(times, path, rows.line[1:], -math.inf, "controls")
    return out


def load_data(
    raw: Any,
    root: Path,
    inputs: tuple[str, ...],
    sensors: list[tuple[tuple[str, ...], int]],
    measurement_names: tuple[str, ...],
    state_names: tuple[str, ...],
    t0: float,
) -> DataSpec:
    """Read ``[data]``: ``sensors`` gives each sensor's component names and landmark
    count (0 for a linear sensor)."""
    from beliefsim.scenarios.keys import check

    t = check(raw, "data", DATA_KEYS)
    paths: dict[str, Any] = {k: t[k] for k in ("controls", "measurements", "truth") if k in t}
    files: dict[str, bytes] = {}

    data, rows, path = _read(root, "controls", t["controls"], "data.controls")
    files["controls"] = data
    vals = _columns(rows, path, ["t", *inputs], "controls", math.inf)
    _times(vals[:, 0].tolist(), path, rows.line[1:], t0, "controls")
    controls_t, controls_u = vals[:, 0].copy(), vals[:, 1:].copy()

    data, rows, path = _read(root, "measurements", t["measurements"], "data.measurements")
    files["measurements"] = data
    header = _header(rows, path, ["t", "sensor", "landmark"], extra_ok=True)
    for h in header:
        if h not in ("t", "sensor", "landmark") and h not in measurement_names:
            raise DataError(
                f"{path}: line {rows.line[0]}: unknown column {h!r} (expected t, sensor, "
                "landmark and "
                f"measurement names {', '.join(measurement_names)})"
            )
    it, js, ls = (header.index(c) for c in ("t", "sensor", "landmark"))
    body = rows[1:]
    M = len(body)
    meas_t = np.empty(M)
    meas_sensor = np.empty(M, dtype=np.int64)
    meas_landmark = np.full(M, -1, dtype=np.int64)
    meas_z = np.full((M, len(measurement_names)), math.nan)
    for r, row in enumerate(body):
        line = rows.line[r + 1]
        if len(row) != len(header):
            raise DataError(f"{path}: line {line}: expected {len(header)} fields, got {len(row)}")
        meas_t[r] = _number(row[it], path, line, it + 1, "t")
        cell = row[js].strip()
        if not cell.isdigit() or int(cell) >= len(sensors):
            raise DataError(
                f"{path}: line {line}, column {js + 1} (sensor): expected a sensor index below "
                f"{len(sensors)}, got {row[js]!r}"
            )
        j = int(cell)
        meas_sensor[r] = j
        names, n_land = sensors[j]
        cell = row[ls].strip()
        if n_land:
            if not cell.isdigit() or 0 < n_land <= int(cell):
                below = f" below {n_land}" if n_land > 0 else ""
                raise DataError(
                    f"{path}: line {line}, column {ls + 1} (landmark): expected a landmark index"
                    f"{below} for sensor {j}, got {row[ls]!r}"
                )
            meas_landmark[r] = int(cell)
        elif cell:
            raise DataError(
                f"{path}: line {line}, column {ls + 1} (landmark): expected an empty cell for "
                f"sensor {j} (a linear sensor), got {row[ls]!r}"
            )
        for name in names:
            if name not in header:
                raise DataError(
                    f"{path}: line {rows.line[0]}: missing column {name!r} (sensor {j}'s)"
                )
            ci = header.index(name)
            meas_z[r, measurement_names.index(name)] = _number(row[ci], path, line, ci + 1, name)
    _times(meas_t.tolist(), path, rows.line[1:], -math.inf, "measurements")

    truth_t = truth_x = None
    if "truth" in t:
        data, rows, path = _read(root, "truth", t["truth"], "data.truth")
        files["truth"] = data
        tv = _columns(rows, path, ["t", *state_names], "truth", TRUTH_BOUND)
        _times(tv[:, 0].tolist(), path, rows.line[1:], -math.inf, "truth")
        truth_t, truth_x = tv[:, 0].copy(), tv[:, 1:].copy()
    return DataSpec(
        paths=paths,
        root=root,
        t0=t0,
        controls_t=controls_t,
        controls_u=controls_u,
        meas_t=meas_t,
        meas_sensor=meas_sensor,
        meas_landmark=meas_landmark,
        meas_z=meas_z,
        truth_t=truth_t,
        truth_x=truth_x,
        raw=files,
    )


def interpolate_truth(spec: DataSpec, times: Array, angular: tuple[bool, ...]) -> Array:
    """The truth at ``times`` (E,), (E, n): linear between its rows, headings on the circle
    (unwrapped, interpolated, wrapped); NaN outside the truth's time span."""
    assert spec.truth_t is not None and spec.truth_x is not None
    tt, xx = spec.truth_t, spec.truth_x
    out = np.full((len(times), xx.shape[1]), math.nan)
    inside = (times >= tt[0]) & (times <= tt[-1])
    for c in range(xx.shape[1]):
        col = np.unwrap(xx[:, c]) if angular[c] else xx[:, c]
        v = np.interp(times[inside], tt, col)
        out[inside, c] = wrap(v) if angular[c] else v
    return out

"""Scenario files: TOML validated once into frozen values (``scenarios.values``).

Every check (``scenarios.checks``) raises ScenarioError naming the dotted field,
what was expected and what came (``sensors[0].every: expected a positive
integer, got 0``); independent parts are all checked, so ``validate`` lists every
error of a file. Nothing downstream re-validates: a ``Scenario`` is correct by
construction.

The file format is documented in docs/guide/scenario-files.md; presets live
beside this module in ``presets/``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from beliefsim.errors import ScenarioError
from beliefsim.scenarios.checks import (
    Errors,
    Matrix,
    Vector,
    covariance,
    fail,
    number,
    positive,
    positive_int,
    seed_value,
    string,
    table,
    vector,
)
from beliefsim.scenarios.keys import Key, check, get
from beliefsim.scenarios.tables import parse_filter, parse_motion, parse_sensor
from beliefsim.scenarios.values import (
    MotionSpec,
    Scenario,
    SensorSpec,
)

T = TypeVar("T")

_NAME = Key("name", "the scenario's name (records, figures, out/NAME)")
_ABOUT = Key("description", "one line on what it is", "")
_SEED = Key("seed", "the run's seed (its random streams: decision 0001)", 0)
_TABLES = (
    Key("motion", "[motion]: the motion model"),
    Key("initial", "[initial]: the initial belief (and the truth's start)"),
    Key("sensors", "[[sensors]]: one table per sensor"),
    Key("filter", "[filter]: the filter and its own noise model"),
)
#: a simulated run's top-level keys (control: required where the motion has inputs)
TOP_KEYS = (
    _NAME, _ABOUT, _SEED,
    Key("steps", "how many motion steps"),
    Key("dt", "the step (s)"),
    *_TABLES,
    Key("control", "[control]: the inputs from t = 0, and their segments", None,
        "required with inputs"),
)  # fmt: skip
#: a data run's: the controls file gives the steps and their times (dt optional)
DATA_KEYS = (
    _NAME, _ABOUT, _SEED,
    Key("data", "[data]: the recorded files"),
    Key("dt", "a linear model's fixed step (s); others take each row's own", None,
        "the rows' median interval"),
    *_TABLES,
    Key("control", "[control]: unused on recorded data", None),
)  # fmt: skip
INITIAL_KEYS = (
    Key("state", "the initial mean (and the simulated truth's start)"),
    Key("cov", "P_0 (may be singular: the seed's start is known exactly)"),
    Key("t", "the start time (s; a data run's first row follows it)", 0.0),
)
CONTROL_KEYS = (
    Key("<inputs>", "one value per input of the motion (u_r, u_l for diff_drive and linear "
        "with two inputs; distance, turn for odometry; dx, dy, dtheta for se2)"),
    Key("segments", "[[control.segments]]: a start time t and the inputs it changes", ()),
    Key("segments_file", "or a CSV of them (t, then the inputs)", None),
)  # fmt: skip


def from_dict(raw: Mapping[str, Any], source: str = "", root: Path | None = None) -> Scenario:
    """Validate a parsed TOML document into a Scenario (ScenarioError names the field).

    ``root``: the folder ``[data]`` file names are relative to (the scenario file's).
    """
    try:
        return _from_dict(raw, source, root)
    except ScenarioError as e:
        raise e.with_source(source) from None


def _from_dict(raw: Mapping[str, Any], source: str, root: Path | None = None) -> Scenario:
    """Each independent part is checked even when another fails, so that ``validate``
    can list every error of a file; parts that build on a failed one are skipped."""
    errs = Errors()
    if not isinstance(raw, Mapping):
        raise fail("", "a table", raw)
    is_data = isinstance(raw, Mapping) and "data" in raw
    if is_data:
        errs.part(check, raw, "", DATA_KEYS)
    else:
        errs.part(check, raw, "", TOP_KEYS)
    top: Mapping[str, Any] = raw

    def get(key: str, fn: Callable[[Any, str], T], default: Any = None) -> T | None:
        if key not in top and default is None:
            return None
        return errs.part(fn, top.get(key, default), key)

    name = get("name", string)
    description = get("description", string, "")
    seed = get("seed", seed_value, 0)
    steps = get("steps", positive_int) if not is_data else 0
    dt = get("dt", positive) if "dt" in top or not is_data else 0.0
    motion = errs.part(parse_motion, top["motion"], root) if "motion" in top else None
    inputs = motion.inputs if motion is not None else INPUTS
    control: Any = None
    if "control" in top:
        control = errs.part(_parse_control, top["control"], inputs, root)
    elif is_data or not inputs:
        control = (tuple(0.0 for _ in inputs), ())
    else:
        errs.errors.append(ScenarioError("control", "missing required key"))
    initial = sensors = filt = None
    shape = motion or _motion_shape(top.get("motion"))  # enough to check what builds on it
    if shape is not None:
        if "initial" in top:
            initial = errs.part(_parse_initial, top["initial"], shape.n)
        if "sensors" in top:
            sensors = _parse_sensors(top["sensors"], shape, errs, is_data, root)
    if motion is not None and sensors is not None and "filter" in top:
        filt = errs.part(parse_filter, top["filter"], motion, sensors)
    errs.raise_any()
    assert name is not None and description is not None and seed is not None
    assert steps is not None and dt is not None and motion is not None and control is not None
    assert initial is not None and sensors is not None and filt is not None
    initial_state, initial_cov, initial_t = initial
    control_u, segments = control
    data = None
    if is_data:
        data, steps, dt = _parse_data(top["data"], root, motion, sensors, dt, initial_t)
    sc = Scenario(
        name=name,
        description=description,
        seed=seed,
        steps=steps,
        dt=dt,
        motion=motion,
        control=control_u,
        segments=segments,
        data=data,
        initial_state=initial_state,
        initial_cov=initial_cov,
        initial_t=initial_t,
        sensors=sensors,
        filter=filt,
        source=source,
    )
    if motion.ref is not None or any(s.ref is not None for s in sensors):
        from beliefsim.scenarios.usercode import check_jacobians

        check_jacobians(sc)  # a model named in the file: its Jacobians, as build_scenario's
    return sc


def _motion_shape(raw: Any) -> MotionSpec | None:
    """A stand-in for a ``[motion]`` that failed its checks but whose type and state size
    are clear (a bad wheelbase, a bad noise): the sensors and the initial state can still
    be checked against it. None when even those are unclear (its kind's ``shape``)."""
    from beliefsim.scenarios.kinds import MOTION_KINDS

    if not isinstance(raw, Mapping) or raw.get("type") not in MOTION_KINDS:
        return None
    return MOTION_KINDS[raw["type"]].shape(raw)


INPUTS = ("u_r", "u_l")


def _parse_data(
    raw: Any, root: Path | None, motion: MotionSpec, sensors: tuple[SensorSpec, ...],
    dt: float, t0: float,
) -> tuple[Any, int, float]:  # fmt: skip
    """Read the data files; the steps are the controls rows, dt (when not given) their
    median interval. A linear model needs its rows dt apart."""
    from beliefsim.scenarios.data import load_data

    names: list[str] = []
    for sp in sensors:
        names += [m for m in sp.measurement_names if m not in names]
    # (names, landmarks): -1 for a SLAM sensor without a map (any label names a landmark)
    per_sensor = [
        (sp.measurement_names, -1 if sp.is_landmark and not sp.landmarks else len(sp.landmarks))
        for sp in sensors
    ]
    data = load_data(
        raw, root or Path("."), motion.inputs, per_sensor, tuple(names), motion.state_names, t0
    )
    steps_t = np.diff(np.concatenate([[data.t0], data.controls_t]))
    if motion.type == "linear":
        if not dt:
            raise ScenarioError("dt", "missing required key (a linear model's fixed step)")
        off = np.abs(steps_t - dt) > 1e-9 * dt
        if off.any():
            i = int(np.flatnonzero(off)[0])
            raise ScenarioError(
                "data.controls",
                f"expected rows {dt!r} s apart (a linear model's fixed step), got "
                f"{float(steps_t[i])!r} s before line {i + 2}",
            )
    return data, data.steps, dt or float(np.median(steps_t))


def _parse_control(
    raw: Any, inputs: tuple[str, ...] = INPUTS, root: Path | None = None
) -> tuple[Vector, tuple[tuple[float, Vector], ...]]:
    """``[control]``: the inputs from t = 0, and ``[[control.segments]]``, each a start
    time t (increasing) and the inputs it changes (the others keep their values), or
    ``segments_file``: a CSV of them (t, then the inputs; the resolved scenario holds
    them inline, so a record reruns without the file)."""
    ctl = table(raw, "control", inputs, tuple(k.name for k in CONTROL_KEYS[1:]))
    u = tuple(number(ctl[k], f"control.{k}") for k in inputs)
    if "segments_file" in ctl:
        if "segments" in ctl:
            raise ScenarioError("control", "expected segments or segments_file, got both")
        from beliefsim.scenarios.data import read_segments

        ctl["segments"] = read_segments(ctl["segments_file"], root or Path("."), inputs)
    segs_raw = ctl.get("segments", [])
    if not isinstance(segs_raw, list) or not all(isinstance(g, Mapping) for g in segs_raw):
        raise fail("control.segments", "an array of tables ([[control.segments]])", segs_raw)
    segments: list[tuple[float, Vector]] = []
    last = -math.inf
    for i, g in enumerate(segs_raw):
        path = f"control.segments[{i}]"
        seg = table(g, path, ("t",), inputs)
        t0 = number(seg["t"], f"{path}.t")
        if t0 < 0 or t0 <= last:
            expected = "a time >= 0" if i == 0 else f"a time after {last:g} (segments in order)"
            raise fail(f"{path}.t", expected, seg["t"])
        if not any(k in seg for k in inputs):
            raise ScenarioError(path, f"expected new values for {' or '.join(inputs)}, got none")
        prev = segments[-1][1] if segments else u
        segments.append(
            (t0, tuple(number(seg[k], f"{path}.{k}") if k in seg else prev[c]
                       for c, k in enumerate(inputs)))
        )  # fmt: skip
        last = t0
    return u, tuple(segments)


def _parse_initial(raw: Any, n: int) -> tuple[Vector, Matrix, float]:
    init = check(raw, "initial", INITIAL_KEYS)
    errs = Errors()
    state = errs.part(vector, init["state"], "initial.state", n)
    cov = errs.part(covariance, init["cov"], "initial.cov", n)
    t0 = errs.part(number, get(init, INITIAL_KEYS, "t"), "initial.t")
    errs.raise_any()
    assert state is not None and cov is not None and t0 is not None
    return state, cov, t0


def _parse_sensors(
    raw: Any, motion: MotionSpec, errs: Errors, is_data: bool = False, root: Path | None = None
) -> tuple[SensorSpec, ...] | None:
    """Every sensor checked on its own; None when any failed."""
    if not isinstance(raw, list):
        errs.part(_raise, fail("sensors", "an array of tables ([[sensors]])", raw))
        return None

    def one(i: int, s: Any) -> SensorSpec | None:
        path = f"sensors[{i}]"
        if is_data and isinstance(s, Mapping):  # the measurements file says when
            if "every" in s:
                errs.part(_no_every, path)
                return None
            s = {**s, "every": 1}
        return errs.part(parse_sensor, s, path, motion, is_data, root)

    parsed = [one(i, s) for i, s in enumerate(raw)]
    if any(s is None for s in parsed):
        return None
    return tuple(s for s in parsed if s is not None)


def _no_every(path: str) -> None:
    raise ScenarioError(
        f"{path}.every", "unknown key in a data run (the measurements file says when it reports)"
    )


def _raise(err: ScenarioError) -> None:
    raise err

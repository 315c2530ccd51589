"""Scenario files: TOML validated once into frozen values (``scenarios.values``).

Every check (``scenarios.checks``) raises ScenarioError naming the dotted field,
what was expected and what came (``sensors[0].every: expected a positive
integer, got 0``); independent parts are all checked, so ``validate`` lists every
error of a file. Nothing downstream re-validates: a ``Scenario`` is correct by
construction.

The file format is documented in the README ("Scenario files"); presets live
beside this module in ``presets/``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from beliefsim.errors import ScenarioError
from beliefsim.filters import registry
from beliefsim.scenarios.checks import (
    Errors,
    Matrix,
    Vector,
    choice,
    covariance,
    fail,
    flag,
    matrix,
    number,
    positive,
    positive_int,
    seed_value,
    string,
    table,
    vector,
)
from beliefsim.scenarios.values import (
    LANDMARK_PARTS,
    MOTION_TYPES,
    SENSOR_TYPES,
    FilterSpec,
    MotionSpec,
    Scenario,
    SensorSpec,
)

T = TypeVar("T")

TOP_REQUIRED = ("name", "steps", "dt", "motion", "initial", "sensors", "filter")
TOP_OPTIONAL = ("description", "seed", "control")  # control: required with inputs
#: a data run: the controls file gives the steps and their times (dt optional)
DATA_REQUIRED = ("name", "data", "motion", "initial", "sensors", "filter")
DATA_OPTIONAL = ("description", "seed", "dt", "control")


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
        errs.part(table, raw, "", DATA_REQUIRED, DATA_OPTIONAL)
    else:
        errs.part(table, raw, "", TOP_REQUIRED, TOP_OPTIONAL)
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
    motion = errs.part(_parse_motion, top["motion"]) if "motion" in top else None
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
            sensors = _parse_sensors(top["sensors"], shape, errs, is_data)
    if motion is not None and sensors is not None and "filter" in top:
        filt = errs.part(_parse_filter, top["filter"], motion, sensors)
    errs.raise_any()
    assert name is not None and description is not None and seed is not None
    assert steps is not None and dt is not None and motion is not None and control is not None
    assert initial is not None and sensors is not None and filt is not None
    initial_state, initial_cov, initial_t = initial
    control_u, segments = control
    data = None
    if is_data:
        data, steps, dt = _parse_data(top["data"], root, motion, sensors, dt, filt, initial_t)
    return Scenario(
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


def _motion_shape(raw: Any) -> MotionSpec | None:
    """A stand-in for a ``[motion]`` that failed its checks but whose type and state size
    are clear (a bad wheelbase, a bad noise): the sensors and the initial state can still
    be checked against it. None when even those are unclear."""
    if not isinstance(raw, Mapping) or raw.get("type") not in MOTION_TYPES:
        return None
    zero2 = ((0.0, 0.0), (0.0, 0.0))
    if raw["type"] in ("diff_drive", "odometry"):
        return MotionSpec(type=raw["type"], noise_cov=zero2, wheel_radius=1.0, wheelbase=1.0)
    A = raw.get("A")
    if not isinstance(A, list) or not A or not all(isinstance(r, list) for r in A):
        return None
    n = len(A)
    eye = tuple(tuple(float(i == j) for j in range(n)) for i in range(n))
    return MotionSpec(type="linear", noise_cov=eye, A=eye)


INPUTS = ("u_r", "u_l")


def _parse_data(
    raw: Any, root: Path | None, motion: MotionSpec, sensors: tuple[SensorSpec, ...],
    dt: float, filt: FilterSpec, t0: float,
) -> tuple[Any, int, float]:  # fmt: skip
    """Read the data files; the steps are the controls rows, dt (when not given) their
    median interval. A linear model needs its rows dt apart."""
    from beliefsim.scenarios.data import load_data

    names: list[str] = []
    for sp in sensors:
        names += [m for m in sp.measurement_names if m not in names]
    per_sensor = [(sp.measurement_names, len(sp.landmarks)) for sp in sensors]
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
    if filt.smooth and motion.type != "linear":
        raise ScenarioError(
            "filter.smooth",
            "expected false for a data run of a nonlinear model (its steps differ in length; "
            "the smoother runs data of a linear model, whose steps are dt apart)",
        )
    return data, data.steps, dt or float(np.median(steps_t))


def _parse_control(
    raw: Any, inputs: tuple[str, ...] = INPUTS, root: Path | None = None
) -> tuple[Vector, tuple[tuple[float, Vector], ...]]:
    """``[control]``: the inputs from t = 0, and ``[[control.segments]]``, each a start
    time t (increasing) and the inputs it changes (the others keep their values), or
    ``segments_file``: a CSV of them (t, then the inputs; the resolved scenario holds
    them inline, so a record reruns without the file)."""
    ctl = table(raw, "control", inputs, ("segments", "segments_file"))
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
    init = table(raw, "initial", ("state", "cov"), ("t",))
    errs = Errors()
    state = errs.part(vector, init["state"], "initial.state", n)
    cov = errs.part(covariance, init["cov"], "initial.cov", n)
    t0 = errs.part(number, init.get("t", 0.0), "initial.t")
    errs.raise_any()
    assert state is not None and cov is not None and t0 is not None
    return state, cov, t0


def _parse_sensors(
    raw: Any, motion: MotionSpec, errs: Errors, is_data: bool = False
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
        return errs.part(_parse_sensor, s, path, motion)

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


def _parse_motion(raw: Any) -> MotionSpec:
    if not isinstance(raw, Mapping):
        raise fail("motion", "a table", raw)
    kind = choice(raw.get("type"), "motion.type", MOTION_TYPES)
    if kind == "python":  # a record of a model written in Python: its names, not its code
        t = table(raw, "motion", ("type", "model", "names", "inputs", "angular", "noise_cov"))
        names = _names(
            t, "motion.names", len(t["names"]) if isinstance(t["names"], list) else 0, ()
        )
        py_inputs = _names(
            t, "motion.inputs", len(t["inputs"]) if isinstance(t["inputs"], list) else 0, ()
        )
        ang = t["angular"]
        if (
            not isinstance(ang, list)
            or len(ang) != len(names)
            or not all(isinstance(a, bool) for a in ang)
        ):
            raise fail("motion.angular", f"{len(names)} booleans", ang)
        cov_raw = t["noise_cov"]
        nw = len(cov_raw) if isinstance(cov_raw, list | tuple) else 0
        return MotionSpec(
            type=kind, noise_cov=covariance(cov_raw, "motion.noise_cov", nw), names=names,
            input_names=py_inputs, angular=tuple(ang), label=string(t["model"], "motion.model"),
        )  # fmt: skip
    if kind == "odometry":
        t = table(
            raw, "motion", ("type",),
            ("noise_cov", "distance_noise", "turn_noise", "turn_per_metre", "floor"),
        )  # fmt: skip
        eye = ((1.0, 0.0), (0.0, 1.0))
        vals = {}
        for key in ("distance_noise", "turn_noise", "turn_per_metre"):
            vals[key] = number(t.get(key, 0.0), f"motion.{key}")
            if vals[key] < 0:
                raise fail(f"motion.{key}", "a standard deviation >= 0", t[key])
        floor = vector(t.get("floor", [0.0, 0.0]), "motion.floor", 2)
        if min(floor) < 0:
            raise fail("motion.floor", "two standard deviations >= 0 (m, rad)", t["floor"])
        return MotionSpec(
            type=kind,
            noise_cov=covariance(t.get("noise_cov", eye), "motion.noise_cov", 2),
            floor=floor,
            distance_noise=vals["distance_noise"],
            turn_noise=vals["turn_noise"],
            turn_per_metre=vals["turn_per_metre"],
        )
    if kind == "linear":
        t = table(raw, "motion", ("type", "A"), ("B", "inputs", "names", "noise_cov",
                                                 "process_cov"))  # fmt: skip
        A = matrix(t["A"], "motion.A", (None, None))
        n = len(A)
        if len(A[0]) != n:
            raise ScenarioError("motion.A", f"expected a square matrix, got {n}x{len(A[0])}")
        B: Matrix = ()
        inputs: tuple[str, ...] | None = ()
        if "B" in t:
            B = matrix(t["B"], "motion.B", (n, None))
            p = len(B[0])
            inputs = _names(t, "motion.inputs", p, ("u_r", "u_l") if p == 2 else
                            tuple(f"u{i}" for i in range(p)))  # fmt: skip
        elif "inputs" in t:
            raise ScenarioError("motion.inputs", "expected B (n x p) beside it")
        names = _names(t, "motion.names", n, ()) if "names" in t else ()
        if ("noise_cov" in t) == ("process_cov" in t):
            raise ScenarioError(
                "motion",
                "expected one of noise_cov (Sigma_w on the velocity) or process_cov (the "
                "per-step covariance), got " + ("both" if "noise_cov" in t else "neither"),
            )
        key = "noise_cov" if "noise_cov" in t else "process_cov"
        cov = covariance(t[key], f"motion.{key}", n)
        return MotionSpec(
            type=kind, noise_cov=cov, A=A, B=B, names=names, input_names=inputs,
            per_step=key == "process_cov",
        )  # fmt: skip
    t = table(raw, "motion", ("type", "wheel_radius", "wheelbase", "noise_cov"))
    return MotionSpec(
        type=kind,
        noise_cov=covariance(t["noise_cov"], "motion.noise_cov", 2),
        wheel_radius=positive(t["wheel_radius"], "motion.wheel_radius"),
        wheelbase=positive(t["wheelbase"], "motion.wheelbase"),
    )


def _names(
    t: Mapping[str, Any], path: str, count: int, default: tuple[str, ...]
) -> tuple[str, ...]:
    """A list of ``count`` distinct identifiers at ``path`` (or the default)."""
    key = path.rsplit(".", 1)[-1]
    raw = t.get(key, list(default))
    if not isinstance(raw, list) or len(raw) != count:
        raise fail(path, f"a list of {count} names", raw)
    out = tuple(string(v, f"{path}[{i}]") for i, v in enumerate(raw))
    for i, v in enumerate(out):
        if not v.isidentifier():
            raise fail(f"{path}[{i}]", "a name of letters, digits and _", v)
        if v in out[:i]:
            raise fail(f"{path}[{i}]", "distinct names", v)
    return out


def _parse_sensor(raw: Any, path: str, motion: MotionSpec) -> SensorSpec:
    if not isinstance(raw, Mapping):
        raise fail(path, "a table", raw)
    kind = choice(raw.get("type"), f"{path}.type", SENSOR_TYPES)
    n = motion.n
    if kind == "python":
        t = table(raw, path, ("type", "every", "model", "names", "angular", "noise_cov"), ("gate",))
        m = len(t["names"]) if isinstance(t["names"], list) else 0
        names = _names(t, f"{path}.names", m, ())
        ang = t["angular"]
        if not isinstance(ang, list) or len(ang) != m or not all(isinstance(a, bool) for a in ang):
            raise fail(f"{path}.angular", f"{m} booleans", ang)
        return SensorSpec(
            type=kind, every=positive_int(t["every"], f"{path}.every"),
            noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m), names=names,
            angular=tuple(ang), label=string(t["model"], f"{path}.model"),
            gate=_gate(t["gate"], f"{path}.gate") if "gate" in t else None,
        )  # fmt: skip
    if kind == "linear":
        t = table(raw, path, ("type", "every", "C", "noise_cov"), ("names", "gate"))
        C = matrix(t["C"], f"{path}.C", (None, n))
        m = len(C)
        default = motion.state_names[:m] if m <= n else tuple(f"z{i}" for i in range(m))
        names_raw = t.get("names", list(default))
        if not isinstance(names_raw, list) or len(names_raw) != m:
            raise fail(f"{path}.names", f"a list of {m} names", names_raw)
        names = tuple(string(v, f"{path}.names[{i}]") for i, v in enumerate(names_raw))
        for i, v in enumerate(names):
            if not v.isidentifier():
                raise fail(f"{path}.names[{i}]", "a name of letters, digits and _", v)
            if v in names[:i]:
                raise fail(f"{path}.names[{i}]", "names distinct within the sensor", v)
        return SensorSpec(
            type=kind,
            every=positive_int(t["every"], f"{path}.every"),
            noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m),
            C=C,
            names=names,
            gate=_gate(t["gate"], f"{path}.gate") if "gate" in t else None,
        )
    extra = ("bias", "estimate_bias", "bias_prior", "bias_walk") if kind == "range" else ()
    t = table(
        raw, path, ("type", "every", "noise_cov"),
        ("landmark", "landmarks", "max_range", "gate", *extra),
    )  # fmt: skip
    if not motion.heading:
        raise ScenarioError(
            f"{path}.type",
            f"expected a motion model with a heading (diff_drive, odometry) for {kind}",
        )
    if ("landmark" in t) == ("landmarks" in t):
        raise ScenarioError(
            path,
            "expected one of landmark = [x, y] or landmarks = [[x, y], ...], got "
            + ("both" if "landmark" in t else "neither"),
        )
    if "landmark" in t:
        landmarks: tuple[Vector, ...] = (vector(t["landmark"], f"{path}.landmark", 2),)
    else:
        raw_l = t["landmarks"]
        if not isinstance(raw_l, list) or not raw_l:
            raise fail(f"{path}.landmarks", "a non-empty list of [x, y] pairs", raw_l)
        landmarks = tuple(vector(p, f"{path}.landmarks[{i}]", 2) for i, p in enumerate(raw_l))
    m = len(LANDMARK_PARTS[kind])
    prior: Vector | None = None
    if flag(t.get("estimate_bias", False), f"{path}.estimate_bias"):
        prior = vector(t.get("bias_prior", [0.0, 1.0]), f"{path}.bias_prior", 2)
        if prior[1] <= 0:
            raise fail(f"{path}.bias_prior", "[mean, variance] with a variance > 0", prior)
    elif "bias_prior" in t or "bias_walk" in t:
        key = "bias_prior" if "bias_prior" in t else "bias_walk"
        raise ScenarioError(f"{path}.{key}", "expected estimate_bias = true beside it")
    walk = number(t.get("bias_walk", 0.0), f"{path}.bias_walk")
    if walk < 0:
        raise fail(f"{path}.bias_walk", "a variance per second >= 0", t["bias_walk"])
    return SensorSpec(
        type=kind,
        every=positive_int(t["every"], f"{path}.every"),
        noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m),
        landmarks=landmarks,
        listed="landmarks" in t,
        max_range=positive(t["max_range"], f"{path}.max_range") if "max_range" in t else None,
        names=LANDMARK_PARTS[kind],
        bias=number(t.get("bias", 0.0), f"{path}.bias"),
        bias_prior=prior,
        bias_walk=walk,
        gate=_gate(t["gate"], f"{path}.gate") if "gate" in t else None,
    )


def _gate(value: Any, path: str) -> float:
    """A gate: the probability (0 < p < 1) whose chi-square quantile bounds the NIS."""
    p = number(value, path)
    if not 0.0 < p < 1.0:
        raise fail(path, "a probability between 0 and 1 (such as 0.999)", value)
    return p


def _parse_filter(raw: Any, motion: MotionSpec, sensors: tuple[SensorSpec, ...]) -> FilterSpec:
    kind_raw = raw.get("type") if isinstance(raw, Mapping) else None
    known = isinstance(kind_raw, str) and kind_raw in registry.names()
    opts = registry.options(kind_raw) if known else {}  # type: ignore[arg-type]
    t = table(
        raw,
        "filter",
        ("type",),
        (
            "process_noise_scale",
            "measurement_noise_scale",
            "process_noise_cov",
            "measurement_noise_cov",
            "smooth",
            *opts,
        ),
    )
    kind = string(t["type"], "filter.type")
    if kind not in registry.names():
        raise fail("filter.type", f"one of {', '.join(registry.names())}", kind)
    params = []
    for key, opt in sorted(opts.items()):
        path = f"filter.{key}"
        v = t.get(key, opt.default)
        if opt.kind == "int":
            params.append((key, float(positive_int(v, path))))
        elif opt.kind == "positive":
            params.append((key, positive(v, path)))
        elif opt.kind == "fraction":
            x = number(v, path)
            if not 0.0 <= x <= 1.0:
                raise fail(path, "a number from 0 to 1", v)
            params.append((key, x))
        else:
            params.append((key, number(v, path)))
    if registry.is_linear_only(kind):
        nonlinear = ", ".join(f for f in registry.names() if not registry.is_linear_only(f))
        if motion.type != "linear":
            raise ScenarioError(
                "filter.type",
                f"expected a filter for nonlinear models ({nonlinear}) with motion "
                f"{motion.type!r}, got {kind!r}",
            )
        for i, s in enumerate(sensors):
            if s.type != "linear":
                raise ScenarioError(
                    "filter.type",
                    f"expected a filter for nonlinear models ({nonlinear}) with "
                    f"sensors[{i}] of type {s.type!r}, got {kind!r}",
                )
    nw = motion.n if motion.type == "linear" else 2
    if motion.type == "python":
        nw = len(motion.noise_cov)
    q_cov = (
        covariance(t["process_noise_cov"], "filter.process_noise_cov", nw)
        if "process_noise_cov" in t
        else motion.noise_cov
    )
    if "measurement_noise_cov" in t:
        r_raw = t["measurement_noise_cov"]
        if not isinstance(r_raw, list) or len(r_raw) != len(sensors):
            raise fail(
                "filter.measurement_noise_cov",
                f"a list of {len(sensors)} matrices (one per sensor)",
                r_raw,
            )
        r_cov = tuple(
            covariance(r, f"filter.measurement_noise_cov[{i}]", len(s.measurement_names))
            for i, (r, s) in enumerate(zip(r_raw, sensors, strict=True))
        )
    else:
        r_cov = tuple(s.noise_cov for s in sensors)
    return FilterSpec(
        type=kind,
        process_noise_cov=q_cov,
        measurement_noise_cov=r_cov,
        process_noise_scale=positive(
            t.get("process_noise_scale", 1.0), "filter.process_noise_scale"
        ),
        measurement_noise_scale=positive(
            t.get("measurement_noise_scale", 1.0), "filter.measurement_noise_scale"
        ),
        params=tuple(params),
        smooth=_smooth(t.get("smooth", False), kind),
    )


def _smooth(value: Any, kind: str) -> bool:
    on = flag(value, "filter.smooth")
    if on and kind not in ("kf", "ekf", "ukf"):
        raise ScenarioError(
            "filter.smooth", f"expected a filter with a smoother (kf, ekf, ukf), got {kind!r}"
        )
    return on

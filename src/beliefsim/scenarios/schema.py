"""Scenario files: TOML validated once into frozen values.

Every check raises ScenarioError naming the dotted field, what was expected and
what came (``sensors[0].every: expected a positive integer, got 0``). Nothing
downstream re-validates: a ``Scenario`` is correct by construction.

The file format is documented in the README ("Scenario files"); presets live
beside this module in ``presets/``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar

import numpy as np

from beliefsim.errors import ScenarioError, ScenarioErrors
from beliefsim.filters import registry
from beliefsim.models import DiffDrive, LinearMotion, LinearSensor, RangeBearing
from beliefsim.models.base import MeasurementModel, MotionModel

T = TypeVar("T")
Matrix = tuple[tuple[float, ...], ...]
Vector = tuple[float, ...]

MOTION_TYPES = ("linear", "diff_drive")
SENSOR_TYPES = ("linear", "range_bearing")


# --------------------------------------------------------------------------- values


@dataclass(frozen=True)
class MotionSpec:
    """``[motion]``: the truth's motion model; ``noise_cov`` is Sigma_w of the noise input."""

    type: str
    noise_cov: Matrix
    A: Matrix = ()
    B: Matrix = ()
    wheel_radius: float = 0.0
    wheelbase: float = 0.0

    @property
    def state_names(self) -> tuple[str, ...]:
        if self.type == "diff_drive":
            return ("x", "y", "theta")
        return ("x", "y") if len(self.A) == 2 else tuple(f"s{i}" for i in range(len(self.A)))

    @property
    def n(self) -> int:
        return len(self.state_names)


@dataclass(frozen=True)
class SensorSpec:
    """One ``[[sensors]]`` entry: a sensor model and its rate (``every`` steps)."""

    type: str
    every: int
    noise_cov: Matrix
    C: Matrix = ()
    names: tuple[str, ...] = ()
    landmark: Vector = ()

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return ("range", "bearing") if self.type == "range_bearing" else self.names


@dataclass(frozen=True)
class FilterSpec:
    """``[filter]``: which filter runs and its own noise model (may differ from the truth's).

    The filter uses Sigma_w = process_noise_scale * process_noise_cov and, for sensor i,
    R_i = measurement_noise_scale * measurement_noise_cov[i].
    """

    type: str
    process_noise_cov: Matrix
    measurement_noise_cov: tuple[Matrix, ...]
    process_noise_scale: float = 1.0
    measurement_noise_scale: float = 1.0
    #: the filter's own options (UKF alpha/beta/kappa, PF particles...), defaults filled in
    params: tuple[tuple[str, float], ...] = ()
    #: add the RTS smoother's estimate (smoothed.csv) to the record
    smooth: bool = False


@dataclass(frozen=True)
class Scenario:
    """A fully resolved scenario: every parameter of truth, sensors and filter, and the seed."""

    name: str
    description: str
    seed: int
    steps: int
    dt: float
    motion: MotionSpec
    control: Vector  # (u_r, u_l), rad/s
    initial_state: Vector
    initial_cov: Matrix
    sensors: tuple[SensorSpec, ...]
    filter: FilterSpec
    source: str = field(default="", compare=False)

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.motion.state_names

    @property
    def measurement_names(self) -> tuple[str, ...]:
        """Every sensor's component names, in sensor order (distinct by validation)."""
        return tuple(name for s in self.sensors for name in s.measurement_names)

    def with_seed(self, seed: int) -> Scenario:
        return replace(self, seed=_check_seed(seed, "seed"))

    # -- models ------------------------------------------------------------------

    def truth_motion(self) -> MotionModel:
        """The motion model the truth follows."""
        return _motion_model(self.motion, self.dt, np.array(self.motion.noise_cov))

    def truth_sensors(self) -> tuple[MeasurementModel, ...]:
        """The sensor models the measurements come from."""
        return tuple(_sensor_model(s, self.motion, np.array(s.noise_cov)) for s in self.sensors)

    def filter_motion(self) -> MotionModel:
        """The motion model the filter assumes (its own, possibly mistuned, Sigma_w)."""
        f = self.filter
        return _motion_model(
            self.motion, self.dt, f.process_noise_scale * np.array(f.process_noise_cov)
        )

    @property
    def filter_params(self) -> dict[str, float]:
        """The filter's own options (empty for KF and EKF)."""
        return dict(self.filter.params)

    def filter_sensors(self) -> tuple[MeasurementModel, ...]:
        """The sensor models the filter assumes (its own R for each sensor)."""
        f = self.filter
        return tuple(
            _sensor_model(s, self.motion, f.measurement_noise_scale * np.array(R))
            for s, R in zip(self.sensors, f.measurement_noise_cov, strict=True)
        )

    # -- serialisation -----------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as a TOML-ready dict; ``from_dict`` of it gives it back."""
        m = self.motion
        motion: dict[str, Any] = {"type": m.type}
        if m.type == "linear":
            motion |= {"A": m.A, "B": m.B}
        else:
            motion |= {"wheel_radius": m.wheel_radius, "wheelbase": m.wheelbase}
        motion["noise_cov"] = m.noise_cov
        sensors = []
        for s in self.sensors:
            d: dict[str, Any] = {"type": s.type, "every": s.every}
            if s.type == "linear":
                d |= {"C": s.C, "names": list(s.names)}
            else:
                d["landmark"] = s.landmark
            d["noise_cov"] = s.noise_cov
            sensors.append(d)
        f = self.filter
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "steps": self.steps,
            "dt": self.dt,
            "motion": motion,
            "control": {"u_r": self.control[0], "u_l": self.control[1]},
            "initial": {"state": self.initial_state, "cov": self.initial_cov},
            "filter": {
                "type": f.type,
                "process_noise_scale": f.process_noise_scale,
                "measurement_noise_scale": f.measurement_noise_scale,
                "process_noise_cov": f.process_noise_cov,
                "measurement_noise_cov": list(f.measurement_noise_cov),
                "smooth": f.smooth,
                **{
                    k: (int(v) if registry.options(f.type)[k].kind == "int" else v)
                    for k, v in f.params
                },
            },
            "sensors": sensors,
        }


def _motion_model(m: MotionSpec, dt: float, noise_cov: np.ndarray) -> MotionModel:
    if m.type == "linear":
        return LinearMotion(np.array(m.A), np.array(m.B), dt, noise_cov, state_names=m.state_names)
    return DiffDrive(m.wheel_radius, m.wheelbase, dt, noise_cov)


def _sensor_model(s: SensorSpec, m: MotionSpec, noise_cov: np.ndarray) -> MeasurementModel:
    if s.type == "linear":
        return LinearSensor(np.array(s.C), noise_cov, names=s.names)
    return RangeBearing(np.array(s.landmark), noise_cov)


# --------------------------------------------------------------------------- checks


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        text = repr(list(value))
        return text if len(text) <= 60 else f"a list of {len(value)} items"
    return repr(value)


def _fail(path: str, expected: str, value: Any) -> ScenarioError:
    return ScenarioError(path, f"expected {expected}, got {_describe(value)}")


def _table(
    raw: Any, path: str, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> dict[str, Any]:
    if not isinstance(raw, Mapping):
        raise _fail(path, "a table", raw)
    allowed = set(required) | set(optional)
    errors = []
    for key in raw:
        if key not in allowed:
            where = f"{path}.{key}" if path else key
            errors.append(
                ScenarioError(where, f"unknown key (allowed: {', '.join(sorted(allowed))})")
            )
    for key in required:
        if key not in raw:
            where = f"{path}.{key}" if path else key
            errors.append(ScenarioError(where, "missing required key"))
    if errors:
        raise errors[0] if len(errors) == 1 else ScenarioErrors(errors)
    return dict(raw)


class _Errors:
    """Collects the ScenarioErrors of independent parts of a file (validate lists them all).

    ``part(fn, *args)`` is fn(*args), or None after recording what it raised.
    """

    def __init__(self) -> None:
        self.errors: list[ScenarioError] = []

    def part(self, fn: Callable[..., T], *args: Any) -> T | None:
        try:
            return fn(*args)
        except ScenarioErrors as e:
            self.errors.extend(e.errors)
        except ScenarioError as e:
            self.errors.append(e)
        return None

    def raise_any(self) -> None:
        if len(self.errors) == 1:
            raise self.errors[0]
        if self.errors:
            raise ScenarioErrors(self.errors)


def _number(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(path, "a number", value)
    x = float(value)
    if not math.isfinite(x):
        raise _fail(path, "a finite number", value)
    return x


def _positive(value: Any, path: str) -> float:
    x = _number(value, path)
    if x <= 0.0:
        raise _fail(path, "a positive number", value)
    return x


def _positive_int(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise _fail(path, "a positive integer", value)
    return int(value)


def _check_seed(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _fail(path, "a non-negative integer", value)
    return int(value)


def _flag(value: Any, path: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(path, "true or false", value)
    return value


def _string(value: Any, path: str) -> str:
    if not isinstance(value, str):
        raise _fail(path, "a string", value)
    return value


def _choice(value: Any, path: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise _fail(path, f"one of {', '.join(choices)}", value)
    return value


def _vector(value: Any, path: str, length: int | None = None) -> Vector:
    if not isinstance(value, list | tuple):
        raise _fail(
            path, "a list of numbers" if length is None else f"a list of {length} numbers", value
        )
    if length is not None and len(value) != length:
        raise _fail(path, f"a list of {length} numbers", value)
    return tuple(_number(v, f"{path}[{i}]") for i, v in enumerate(value))


def _matrix(value: Any, path: str, shape: tuple[int | None, int | None]) -> Matrix:
    rows, cols = shape
    want = f"a {rows if rows is not None else 'm'}x{cols if cols is not None else 'n'} matrix"
    if not isinstance(value, list | tuple) or not value:
        raise _fail(path, f"{want} (a list of rows)", value)
    if rows is not None and len(value) != rows:
        raise ScenarioError(path, f"expected {want}, got {len(value)} rows")
    out = []
    for i, row in enumerate(value):
        if not isinstance(row, list | tuple):
            raise _fail(f"{path}[{i}]", "a row (a list of numbers)", row)
        width = cols if cols is not None else len(value[0])
        if len(row) != width:
            raise ScenarioError(path, f"expected {want}, got row {i} with {len(row)} entries")
        out.append(tuple(_number(v, f"{path}[{i}][{j}]") for j, v in enumerate(row)))
    return tuple(out)


def _covariance(value: Any, path: str, size: int) -> Matrix:
    M = _matrix(value, path, (size, size))
    a = np.array(M)
    for i in range(size):
        if a[i, i] < 0.0:
            raise ScenarioError(
                f"{path}[{i}][{i}]", f"expected a non-negative variance, got {M[i][i]!r}"
            )
    scale = max(1.0, float(np.abs(a).max()))
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * scale):
        raise ScenarioError(path, "expected a symmetric covariance matrix, got an asymmetric one")
    lam = float(np.linalg.eigvalsh(a).min())
    if lam < -1e-12 * scale:
        raise ScenarioError(
            path,
            f"expected a positive semidefinite covariance, got smallest eigenvalue {lam:.6g}",
        )
    return M


# --------------------------------------------------------------------------- parse


TOP_REQUIRED = ("name", "steps", "dt", "motion", "control", "initial", "sensors", "filter")
TOP_OPTIONAL = ("description", "seed")


def from_dict(raw: Mapping[str, Any], source: str = "") -> Scenario:
    """Validate a parsed TOML document into a Scenario (ScenarioError names the field)."""
    try:
        return _from_dict(raw, source)
    except ScenarioError as e:
        raise e.with_source(source) from None


def _from_dict(raw: Mapping[str, Any], source: str) -> Scenario:
    """Each independent part is checked even when another fails, so that ``validate``
    can list every error of a file; parts that build on a failed one are skipped."""
    errs = _Errors()
    if not isinstance(raw, Mapping):
        raise _fail("", "a table", raw)
    errs.part(_table, raw, "", TOP_REQUIRED, TOP_OPTIONAL)
    top: Mapping[str, Any] = raw

    def get(key: str, fn: Callable[[Any, str], T], default: Any = None) -> T | None:
        if key not in top and default is None:
            return None
        return errs.part(fn, top.get(key, default), key)

    name = get("name", _string)
    description = get("description", _string, "")
    seed = get("seed", _check_seed, 0)
    steps = get("steps", _positive_int)
    dt = get("dt", _positive)
    motion = errs.part(_parse_motion, top["motion"]) if "motion" in top else None
    control = errs.part(_parse_control, top["control"]) if "control" in top else None
    initial = sensors = filt = None
    shape = motion or _motion_shape(top.get("motion"))  # enough to check what builds on it
    if shape is not None:
        if "initial" in top:
            initial = errs.part(_parse_initial, top["initial"], shape.n)
        if "sensors" in top:
            sensors = _parse_sensors(top["sensors"], shape, errs)
    if motion is not None and sensors is not None and "filter" in top:
        filt = errs.part(_parse_filter, top["filter"], motion, sensors)
    errs.raise_any()
    assert name is not None and description is not None and seed is not None
    assert steps is not None and dt is not None and motion is not None and control is not None
    assert initial is not None and sensors is not None and filt is not None
    initial_state, initial_cov = initial
    return Scenario(
        name=name,
        description=description,
        seed=seed,
        steps=steps,
        dt=dt,
        motion=motion,
        control=control,
        initial_state=initial_state,
        initial_cov=initial_cov,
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
    if raw["type"] == "diff_drive":
        return MotionSpec(type="diff_drive", noise_cov=zero2, wheel_radius=1.0, wheelbase=1.0)
    A = raw.get("A")
    if not isinstance(A, list) or not A or not all(isinstance(r, list) for r in A):
        return None
    n = len(A)
    eye = tuple(tuple(float(i == j) for j in range(n)) for i in range(n))
    return MotionSpec(type="linear", noise_cov=eye, A=eye)


def _parse_control(raw: Any) -> tuple[float, float]:
    ctl = _table(raw, "control", ("u_r", "u_l"))
    return (_number(ctl["u_r"], "control.u_r"), _number(ctl["u_l"], "control.u_l"))


def _parse_initial(raw: Any, n: int) -> tuple[Vector, Matrix]:
    init = _table(raw, "initial", ("state", "cov"))
    errs = _Errors()
    state = errs.part(_vector, init["state"], "initial.state", n)
    cov = errs.part(_covariance, init["cov"], "initial.cov", n)
    errs.raise_any()
    assert state is not None and cov is not None
    return state, cov


def _parse_sensors(raw: Any, motion: MotionSpec, errs: _Errors) -> tuple[SensorSpec, ...] | None:
    """Every sensor checked on its own; None when any failed."""
    if not isinstance(raw, list):
        errs.part(_raise, _fail("sensors", "an array of tables ([[sensors]])", raw))
        return None
    parsed = [errs.part(_parse_sensor, s, f"sensors[{i}]", motion) for i, s in enumerate(raw)]
    if any(s is None for s in parsed):
        return None
    sensors = tuple(s for s in parsed if s is not None)
    seen: dict[str, int] = {}
    for i, s in enumerate(sensors):
        for mname in s.measurement_names:
            if mname in seen:
                errs.errors.append(
                    ScenarioError(
                        f"sensors[{i}]",
                        f"expected measurement names distinct from sensors[{seen[mname]}], "
                        f"got {mname!r} twice",
                    )
                )
                return None
            seen[mname] = i
    return sensors


def _raise(err: ScenarioError) -> None:
    raise err


def _parse_motion(raw: Any) -> MotionSpec:
    if not isinstance(raw, Mapping):
        raise _fail("motion", "a table", raw)
    kind = _choice(raw.get("type"), "motion.type", MOTION_TYPES)
    if kind == "linear":
        t = _table(raw, "motion", ("type", "A", "B", "noise_cov"))
        A = _matrix(t["A"], "motion.A", (None, None))
        n = len(A)
        if len(A[0]) != n:
            raise ScenarioError("motion.A", f"expected a square matrix, got {n}x{len(A[0])}")
        B = _matrix(t["B"], "motion.B", (n, 2))
        cov = _covariance(t["noise_cov"], "motion.noise_cov", n)
        return MotionSpec(type=kind, noise_cov=cov, A=A, B=B)
    t = _table(raw, "motion", ("type", "wheel_radius", "wheelbase", "noise_cov"))
    return MotionSpec(
        type=kind,
        noise_cov=_covariance(t["noise_cov"], "motion.noise_cov", 2),
        wheel_radius=_positive(t["wheel_radius"], "motion.wheel_radius"),
        wheelbase=_positive(t["wheelbase"], "motion.wheelbase"),
    )


def _parse_sensor(raw: Any, path: str, motion: MotionSpec) -> SensorSpec:
    if not isinstance(raw, Mapping):
        raise _fail(path, "a table", raw)
    kind = _choice(raw.get("type"), f"{path}.type", SENSOR_TYPES)
    n = motion.n
    if kind == "linear":
        t = _table(raw, path, ("type", "every", "C", "noise_cov"), ("names",))
        C = _matrix(t["C"], f"{path}.C", (None, n))
        m = len(C)
        default = motion.state_names[:m] if m <= n else tuple(f"z{i}" for i in range(m))
        names_raw = t.get("names", list(default))
        if not isinstance(names_raw, list) or len(names_raw) != m:
            raise _fail(f"{path}.names", f"a list of {m} names", names_raw)
        names = tuple(_string(v, f"{path}.names[{i}]") for i, v in enumerate(names_raw))
        for i, v in enumerate(names):
            if not v.isidentifier():
                raise _fail(f"{path}.names[{i}]", "a name of letters, digits and _", v)
        return SensorSpec(
            type=kind,
            every=_positive_int(t["every"], f"{path}.every"),
            noise_cov=_covariance(t["noise_cov"], f"{path}.noise_cov", m),
            C=C,
            names=names,
        )
    t = _table(raw, path, ("type", "every", "landmark", "noise_cov"))
    if motion.type != "diff_drive":
        raise ScenarioError(
            f"{path}.type", "expected a motion model with a heading (diff_drive) for range_bearing"
        )
    return SensorSpec(
        type=kind,
        every=_positive_int(t["every"], f"{path}.every"),
        noise_cov=_covariance(t["noise_cov"], f"{path}.noise_cov", 2),
        landmark=_vector(t["landmark"], f"{path}.landmark", 2),
        names=("range", "bearing"),
    )


def _parse_filter(raw: Any, motion: MotionSpec, sensors: tuple[SensorSpec, ...]) -> FilterSpec:
    kind_raw = raw.get("type") if isinstance(raw, Mapping) else None
    known = isinstance(kind_raw, str) and kind_raw in registry.names()
    opts = registry.options(kind_raw) if known else {}  # type: ignore[arg-type]
    t = _table(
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
    kind = _string(t["type"], "filter.type")
    if kind not in registry.names():
        raise _fail("filter.type", f"one of {', '.join(registry.names())}", kind)
    params = []
    for key, opt in sorted(opts.items()):
        path = f"filter.{key}"
        v = t.get(key, opt.default)
        if opt.kind == "int":
            params.append((key, float(_positive_int(v, path))))
        elif opt.kind == "positive":
            params.append((key, _positive(v, path)))
        elif opt.kind == "fraction":
            x = _number(v, path)
            if not 0.0 <= x <= 1.0:
                raise _fail(path, "a number from 0 to 1", v)
            params.append((key, x))
        else:
            params.append((key, _number(v, path)))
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
    q_cov = (
        _covariance(t["process_noise_cov"], "filter.process_noise_cov", nw)
        if "process_noise_cov" in t
        else motion.noise_cov
    )
    if "measurement_noise_cov" in t:
        r_raw = t["measurement_noise_cov"]
        if not isinstance(r_raw, list) or len(r_raw) != len(sensors):
            raise _fail(
                "filter.measurement_noise_cov",
                f"a list of {len(sensors)} matrices (one per sensor)",
                r_raw,
            )
        r_cov = tuple(
            _covariance(r, f"filter.measurement_noise_cov[{i}]", len(s.measurement_names))
            for i, (r, s) in enumerate(zip(r_raw, sensors, strict=True))
        )
    else:
        r_cov = tuple(s.noise_cov for s in sensors)
    return FilterSpec(
        type=kind,
        process_noise_cov=q_cov,
        measurement_noise_cov=r_cov,
        process_noise_scale=_positive(
            t.get("process_noise_scale", 1.0), "filter.process_noise_scale"
        ),
        measurement_noise_scale=_positive(
            t.get("measurement_noise_scale", 1.0), "filter.measurement_noise_scale"
        ),
        params=tuple(params),
        smooth=_smooth(t.get("smooth", False), kind),
    )


def _smooth(value: Any, kind: str) -> bool:
    flag = _flag(value, "filter.smooth")
    if flag and kind not in ("kf", "ekf", "ukf"):
        raise ScenarioError(
            "filter.smooth", f"expected a filter with a smoother (kf, ekf, ukf), got {kind!r}"
        )
    return flag

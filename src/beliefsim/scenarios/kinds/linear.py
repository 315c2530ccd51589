"""``type = "linear"``: the linear sensor z = C x + n (the seed's q1 and q2a sensor) and
the linear motion x' = A x + B u + w (q1's; any dimension, names of its own)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.errors import ScenarioError
from beliefsim.scenarios.checks import (
    Matrix,
    covariance,
    fail,
    gate,
    identifiers,
    matrix,
    positive_int,
    string,
)
from beliefsim.scenarios.keys import Key, check
from beliefsim.scenarios.kinds import (
    EVERY,
    GATE,
    MOTION_TYPE,
    NOISE,
    TYPE,
    MotionKind,
    SensorKind,
    gate_entry,
    register,
    register_motion,
)

if TYPE_CHECKING:
    from beliefsim.models.base import MeasurementModel
    from beliefsim.scenarios.values import MotionSpec, SensorSpec

#: the inputs of a B of two columns, unless named: the wheel rates
WHEELS = ("u_r", "u_l")


SENSOR_KEYS = (
    TYPE, EVERY, Key("C", "the measurement matrix (m x n): z = C x + n"), NOISE,
    Key("names", "the components' names (the record's z_ and nu_ columns)", None,
        "the state's first m names"),
    GATE,
)  # fmt: skip


def parse(
    raw: Mapping[str, Any], path: str, motion: MotionSpec, data_run: bool, root: Path | None
) -> SensorSpec:
    from beliefsim.scenarios.values import SensorSpec

    n = motion.n
    t = check(raw, path, SENSOR_KEYS)
    C = matrix(t["C"], f"{path}.C", (None, n))
    m = len(C)
    default = motion.state_names[:m] if m <= n else tuple(f"z{i}" for i in range(m))
    names_raw = t["names"] if "names" in t else list(default)
    if not isinstance(names_raw, list) or len(names_raw) != m:
        raise fail(f"{path}.names", f"a list of {m} names", names_raw)
    names = tuple(string(v, f"{path}.names[{i}]") for i, v in enumerate(names_raw))
    for i, v in enumerate(names):
        if not v.isidentifier():
            raise fail(f"{path}.names[{i}]", "a name of letters, digits and _", v)
        if v in names[:i]:
            raise fail(f"{path}.names[{i}]", "names distinct within the sensor", v)
    return SensorSpec(
        type="linear",
        every=positive_int(t["every"], f"{path}.every"),
        noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m),
        C=C,
        names=names,
        gate=gate(t["gate"], f"{path}.gate") if "gate" in t else None,
    )


def models(
    spec: SensorSpec, noise_cov: Any, bias_state: int | None, scale_state: int | None
) -> tuple[MeasurementModel, ...]:
    from beliefsim.models import LinearSensor

    return (LinearSensor(np.array(spec.C), noise_cov, names=spec.names),)


def position(spec: SensorSpec, z: Any) -> Any:
    """The least-squares position from C (for C = [[1, 0], [0, 2]]: (z_x, z_y / 2))."""
    return np.linalg.lstsq(np.array(spec.C), z, rcond=None)[0][:2]


KIND = register(SensorKind(
    name="linear",
    parse=parse,
    table=lambda s: {"C": s.C, "names": list(s.names)} | gate_entry(s),
    models=models,
    describe=lambda s: f"linear C = {[list(r) for r in s.C]}",
    keys=SENSOR_KEYS,
    position=position,
    lanes=("lti", "dd"),
))  # fmt: skip


def _default_inputs(p: int) -> tuple[str, ...]:
    return WHEELS if p == 2 else tuple(f"u{i}" for i in range(p))


MOTION_KEYS = (
    MOTION_TYPE,
    Key("A", "the state transition over one step (n x n): x' = A x + B u + w"),
    Key("B", "the input matrix (n x p)", None, "no inputs"),
    Key("inputs", "the inputs' names (the keys of [control])", None, "u_r, u_l for two"),
    Key("names", "the states' names", None, "x, y for two states, else s0, s1, ..."),
    Key("noise_cov", "Sigma_w of a velocity noise (Q = T² Sigma_w); or process_cov", None,
        "one of the two"),
    Key("process_cov", "Q itself, the per-step covariance; or noise_cov", None,
        "one of the two"),
)  # fmt: skip


def parse_motion(raw: Mapping[str, Any], root: Path | None) -> MotionSpec:
    from beliefsim.scenarios.values import MotionSpec

    t = check(raw, "motion", MOTION_KEYS)
    A = matrix(t["A"], "motion.A", (None, None))
    n = len(A)
    if len(A[0]) != n:
        raise ScenarioError("motion.A", f"expected a square matrix, got {n}x{len(A[0])}")
    B: Matrix = ()
    inputs: tuple[str, ...] | None = ()
    if "B" in t:
        B = matrix(t["B"], "motion.B", (n, None))
        inputs = identifiers(t, "motion.inputs", len(B[0]), _default_inputs(len(B[0])))
    elif "inputs" in t:
        raise ScenarioError("motion.inputs", "expected B (n x p) beside it")
    names = identifiers(t, "motion.names", n, ()) if "names" in t else ()
    if ("noise_cov" in t) == ("process_cov" in t):
        raise ScenarioError(
            "motion",
            "expected one of noise_cov (Sigma_w on the velocity) or process_cov (the "
            "per-step covariance), got " + ("both" if "noise_cov" in t else "neither"),
        )
    key = "noise_cov" if "noise_cov" in t else "process_cov"
    cov = covariance(t[key], f"motion.{key}", n)
    return MotionSpec(
        type="linear", noise_cov=cov, A=A, B=B, names=names, input_names=inputs,
        per_step=key == "process_cov",
    )  # fmt: skip


def motion_table(m: MotionSpec) -> dict[str, Any]:
    d: dict[str, Any] = {"A": m.A}
    if m.names:
        d["names"] = list(m.names)
    if m.B:
        d["B"] = m.B
        if m.input_names != _default_inputs(len(m.B[0])):
            d["inputs"] = list(m.input_names or ())
    return d


def motion_model(m: MotionSpec, dt: float, noise_cov: Any) -> Any:
    from beliefsim.models import LinearMotion

    n = len(m.A)
    B = np.array(m.B, dtype=np.float64).reshape(n, -1) if m.B else np.zeros((n, 0))
    return LinearMotion(
        np.array(m.A), B, dt, noise_cov, state_names=m.state_names, per_step=m.per_step
    )


def motion_shape(raw: Mapping[str, Any]) -> MotionSpec | None:
    from beliefsim.scenarios.values import MotionSpec

    A = raw.get("A")
    if not isinstance(A, list) or not A or not all(isinstance(r, list) for r in A):
        return None
    n = len(A)
    eye = tuple(tuple(float(i == j) for j in range(n)) for i in range(n))
    return MotionSpec(type="linear", noise_cov=eye, A=eye)


MOTION = register_motion(MotionKind(
    name="linear",
    parse=parse_motion,
    table=motion_table,
    model=motion_model,
    describe=lambda m: f"linear: A = {list(map(list, m.A))}, B = {list(map(list, m.B))}",
    inputs=WHEELS,
    heading=lambda m: False,
    shape=motion_shape,
    keys=MOTION_KEYS,
    lanes="lti",
))  # fmt: skip

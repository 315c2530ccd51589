"""``type = "python"``: a motion or measurement model written in Python, named ``module:Class``
(``scenarios/pytables.py``, ``scenarios/usercode.py``) or described by a record of
``beliefsim.build_scenario`` (its names, not its code)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beliefsim.scenarios import pytables
from beliefsim.scenarios.checks import gate, identifiers
from beliefsim.scenarios.kinds import (
    MotionKind,
    SensorKind,
    gate_entry,
    register,
    register_motion,
)

if TYPE_CHECKING:
    from beliefsim.models.base import MeasurementModel
    from beliefsim.scenarios.values import MotionSpec, SensorSpec


def parse(
    raw: Mapping[str, Any], path: str, motion: MotionSpec, data_run: bool, root: Path | None
) -> SensorSpec:
    if pytables.named(raw):
        return pytables.named_sensor(raw, path, root, gate)
    return pytables.described_sensor(raw, path, identifiers, gate)


def table_of(s: SensorSpec) -> dict[str, Any]:
    if s.ref is not None:  # named by module:Class: the class gives the rest
        return {"model": s.ref.name, "params": s.ref.params} | gate_entry(s)
    return {"model": s.label, "names": list(s.names), "angular": list(s.angular)} | gate_entry(s)


def models(
    spec: SensorSpec, noise_cov: Any, bias_state: int | None, scale_state: int | None
) -> tuple[MeasurementModel, ...]:
    from beliefsim.models.python import PySensor

    return (PySensor(spec.model, noise_cov, spec.names, spec.angular, spec.label),)


KIND = register(SensorKind(
    name="python",
    parse=parse,
    table=table_of,
    models=models,
    describe=lambda s: f"written in Python: {s.ref.name if s.ref is not None else s.label}",
    writes_noise=lambda s: s.ref is None,
    keys=pytables.SENSOR_KEYS,
    runnable=lambda s: s.model is not None,
))  # fmt: skip


def parse_motion(raw: Mapping[str, Any], root: Path | None) -> MotionSpec:
    if pytables.named(raw):
        return pytables.named_motion(raw, root)
    return pytables.described_motion(raw, identifiers)


def motion_table(m: MotionSpec) -> dict[str, Any]:
    if m.ref is not None:  # named by module:Class: the class gives the rest
        return {"model": m.ref.name, "params": m.ref.params}
    return {"model": m.label, "names": list(m.names), "inputs": list(m.inputs),
            "angular": list(m.angular)}  # fmt: skip


def motion_model(m: MotionSpec, dt: float, noise_cov: Any) -> Any:
    from beliefsim.models.python import PyMotion

    return PyMotion(m.model, dt, noise_cov, m.names, m.angular, m.label)


def motion_describe(m: MotionSpec) -> str:
    if m.ref is not None:
        return f"written in Python: {m.ref.name}, params {m.ref.params}"
    return f"written in Python: {m.label}"


MOTION = register_motion(MotionKind(
    name="python",
    parse=parse_motion,
    table=motion_table,
    model=motion_model,
    describe=motion_describe,
    inputs=(),
    heading=lambda m: m.names[:3] == ("x", "y", "theta"),  # a pose where its names say so
    shape=lambda raw: None,
    writes_noise=lambda m: m.ref is None,
    keys=pytables.MOTION_KEYS,
    runnable=lambda m: m.model is not None,
))  # fmt: skip

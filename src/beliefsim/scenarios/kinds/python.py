"""``type = "python"``: a measurement model written in Python, named ``module:Class``
(``scenarios/pytables.py``, ``scenarios/usercode.py``) or described by a record of
``beliefsim.build_scenario`` (its names, not its code)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beliefsim.scenarios import pytables
from beliefsim.scenarios.checks import gate, identifiers
from beliefsim.scenarios.kinds import SensorKind, gate_entry, register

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
))  # fmt: skip

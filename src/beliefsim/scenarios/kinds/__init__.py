"""Sensor kinds, registered: each kind declares in its own module what the parser, the
writer, the models and the views need of it (docs/ARCHITECTURE.md, "Adding a sensor").

A kind is a ``SensorKind``: its ``name`` (``[[sensors]] type``), ``parse`` (the table
checked into a SensorSpec, every field named in its errors), ``table`` (what a record's
scenario.toml writes for it after ``type`` and ``every``), ``models`` (the measurement
models of a spec, one per landmark), ``describe`` (the report's and ``validate``'s
words) and ``landmark`` (it measures landmarks of a map: the views draw its rays and
rings, SLAM may estimate them). ``SENSOR_KINDS`` maps each name to its kind; the
modules beside this one register the shipped kinds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from beliefsim.models.base import MeasurementModel
    from beliefsim.scenarios.values import MotionSpec, SensorSpec

#: parse(raw table, its dotted path, the motion spec, a data run?, the file's folder)
Parse = Callable[[Mapping[str, Any], str, "MotionSpec", bool, "Path | None"], "SensorSpec"]
#: models(spec, the noise covariance to use, the bias state's index, the scale state's)
Models = Callable[["SensorSpec", Any, "int | None", "int | None"], "tuple[MeasurementModel, ...]"]


@dataclass(frozen=True)
class SensorKind:
    name: str
    parse: Parse
    table: Callable[[SensorSpec], dict[str, Any]]
    models: Models
    describe: Callable[[SensorSpec], str]
    landmark: bool = False
    #: the record's scenario.toml writes the sensor's noise_cov (a model written in Python
    #: named by module:Class gives its own)
    writes_noise: Callable[[SensorSpec], bool] = lambda spec: True


SENSOR_KINDS: dict[str, SensorKind] = {}


def register(kind: SensorKind) -> SensorKind:
    SENSOR_KINDS[kind.name] = kind
    return kind


def kind_of(spec: SensorSpec) -> SensorKind:
    return SENSOR_KINDS[spec.type]


def gate_entry(spec: SensorSpec) -> dict[str, Any]:
    """``gate`` as a record writes it: only where the sensor has one."""
    return {} if spec.gate is None else {"gate": spec.gate}


# the shipped kinds register themselves (each in its own module); imported here so that
# the registry is whole whenever it is read
from beliefsim.scenarios.kinds import compass, landmarks, linear, python  # noqa: E402,F401

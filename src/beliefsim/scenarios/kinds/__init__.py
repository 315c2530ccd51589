"""Model kinds, registered: each sensor and motion kind declares in its own module what
the parser, the writer, the models, the report and the views need of it
(docs/ARCHITECTURE.md, "Adding a sensor").

A kind is a ``SensorKind``: its ``name`` (``[[sensors]] type``), ``parse`` (the table
checked into a SensorSpec, every field named in its errors), ``table`` (what a record's
scenario.toml writes for it after ``type`` and ``every``), ``models`` (the measurement
models of a spec, one per landmark), ``describe`` (the report's and ``validate``'s
words) and ``landmark`` (it measures landmarks of a map: the views draw its rays and
rings, SLAM may estimate them). What the views, SLAM and the engines need of a kind it
declares too: ``position`` and ``polar`` (where a measurement puts the robot or the
landmark, for the trajectory figure's rays), ``slam_model`` (the model SLAM runs with
the landmark as a state; None: it cannot estimate its map), ``batched`` (whether the
numpy engine runs a spec of it) and ``lanes`` (the compiled lanes' kernel families
that hold its measurement). ``SENSOR_KINDS`` maps each name to its kind; the modules beside this one
register the shipped kinds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beliefsim.scenarios.keys import Key

if TYPE_CHECKING:
    from beliefsim.models.base import MeasurementModel
    from beliefsim.scenarios.values import MotionSpec, SensorSpec

#: parse(raw table, its dotted path, the motion spec, a data run?, the file's folder)
Parse = Callable[[Mapping[str, Any], str, "MotionSpec", bool, "Path | None"], "SensorSpec"]
#: models(spec, the noise covariance to use, the bias state's index, the scale state's)
Models = Callable[["SensorSpec", Any, "int | None", "int | None"], "tuple[MeasurementModel, ...]"]
#: slam_model(spec, R, the bias state's index, the scale state's): one model whose
#: landmark is an argument (``h_at(x, M)``), for every landmark of the filter's map
SlamModel = Callable[["SensorSpec", Any, "int | None", "int | None"], "MeasurementModel"]
#: polar(z, the estimate's range to the landmark, its bearing from the heading): the range
#: and bearing the measurement z says (what it does not measure taken from the estimate)
Polar = Callable[[Any, float, float], "tuple[float, float]"]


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
    #: its table's keys, each with its meaning and default (scenarios/keys.py): what the
    #: parser checks and ``beliefsim keys`` lists
    keys: tuple[Key, ...] = ()
    #: the robot position a measurement z implies by itself, or None (a position sensor)
    position: Callable[[SensorSpec, Any], Any] | None = None
    #: a landmark sensor's range and bearing read from z (the trajectory figure's rays)
    polar: Polar | None = None
    #: the model SLAM runs (``estimate_landmarks``); None: this kind cannot build a map
    slam_model: SlamModel | None = None
    #: the numpy engine runs a spec of this kind (else runs go one by one)
    batched: Callable[[SensorSpec], bool] = lambda spec: True
    #: the spec has its model's code (a model written in Python read back from a record
    #: that describes it, not naming its module, has not: nothing can run it)
    runnable: Callable[[SensorSpec], bool] = lambda spec: True
    #: the compiled lanes' kernel families that hold this kind's measurement ("lti": linear
    #: motion, "dd": the differential drive; engine/fast.py)
    lanes: tuple[str, ...] = ()


SENSOR_KINDS: dict[str, SensorKind] = {}


@dataclass(frozen=True)
class MotionKind:
    """A ``[motion] type``: ``parse`` (the table, and the scenario file's folder, into a
    MotionSpec), ``table`` (what a record writes after ``type``, before the noise),
    ``model`` (spec, dt, noise covariance -> the MotionModel over a step of dt),
    ``describe`` (the report's words), ``inputs`` (its default input names: the keys of
    ``[control]``, the controls file's columns), ``heading`` (whether a spec's state is a
    pose x, y, theta) and ``shape`` (a stand-in spec of the right state size for a table that
    failed its checks, so that the sensors and the initial state are still checked)."""

    name: str
    parse: Callable[[Mapping[str, Any], Path | None], MotionSpec]
    table: Callable[[MotionSpec], dict[str, Any]]
    model: Callable[[MotionSpec, float, Any], Any]
    describe: Callable[[MotionSpec], str]
    inputs: tuple[str, ...]
    heading: Callable[[MotionSpec], bool]
    shape: Callable[[Mapping[str, Any]], MotionSpec | None]
    writes_noise: Callable[[MotionSpec], bool] = lambda spec: True
    keys: tuple[Key, ...] = ()
    #: the numpy engine runs a spec of this kind (else runs go one by one)
    batched: Callable[[MotionSpec], bool] = lambda spec: True
    #: the spec has its model's code (as SensorKind.runnable)
    runnable: Callable[[MotionSpec], bool] = lambda spec: True
    #: the compiled lanes' kernel family for this kind ("lti", "dd"), or None
    lanes: str | None = None


MOTION_KINDS: dict[str, MotionKind] = {}


def register_motion(kind: MotionKind) -> MotionKind:
    MOTION_KINDS[kind.name] = kind
    return kind


def register(kind: SensorKind) -> SensorKind:
    SENSOR_KINDS[kind.name] = kind
    return kind


#: the keys every sensor table has
TYPE = Key("type", "the sensor's kind")
EVERY = Key("every", "reports every N steps (not in a data run: its measurements say when)")
NOISE = Key("noise_cov", "R, the measurement noise covariance")
GATE = Key("gate", "reject a measurement whose NIS exceeds the chi-square quantile of this "
           "probability (a rejected row)", None)  # fmt: skip
#: ... and every motion table
MOTION_TYPE = Key("type", "the motion model's kind")


def kind_of(spec: SensorSpec) -> SensorKind:
    return SENSOR_KINDS[spec.type]


def motion_kind_of(spec: MotionSpec) -> MotionKind:
    return MOTION_KINDS[spec.type]


def gate_entry(spec: SensorSpec) -> dict[str, Any]:
    """``gate`` as a record writes it: only where the sensor has one."""
    return {} if spec.gate is None else {"gate": spec.gate}


# the shipped kinds register themselves (each in its own module); imported here so that
# the registry is whole whenever it is read
from beliefsim.scenarios.kinds import (  # noqa: E402,F401
    compass,
    diff_drive,
    landmarks,
    linear,
    odometry,
    python,
    se2,
)

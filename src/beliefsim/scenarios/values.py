"""Scenario values: the frozen dataclasses a scenario file is validated into.

A ``Scenario`` is correct by construction (``scenarios.schema`` checks every
field once); it folds the configuration into the models the truth and the
filter use (``truth_motion``, ``filter_motion``, ``filter_sensors``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim.filters import registry
from beliefsim.models import (
    BearingOnly,
    DiffDrive,
    LinearMotion,
    LinearSensor,
    RangeBearing,
    RangeOnly,
)
from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.scenarios.checks import Matrix, Vector, seed_value

MOTION_TYPES = ("linear", "diff_drive")
SENSOR_TYPES = ("linear", "range_bearing", "range", "bearing")
#: The landmark sensors and the measurement components each reports per landmark.
LANDMARK_PARTS: dict[str, tuple[str, ...]] = {
    "range_bearing": ("range", "bearing"),
    "range": ("range",),
    "bearing": ("bearing",),
}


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
    #: a landmark sensor's map: one (x, y) per landmark
    landmarks: tuple[Vector, ...] = ()
    #: the map was given as a list (``landmarks = [...]``): the record names each
    #: update's sensor and landmark; ``landmark = [x, y]`` (the seed's) does not
    listed: bool = False
    #: landmarks farther than this from the truth are not seen (None: all are)
    max_range: float | None = None

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return LANDMARK_PARTS.get(self.type, self.names)

    @property
    def is_landmark(self) -> bool:
        return self.type in LANDMARK_PARTS

    @property
    def landmark(self) -> Vector:
        """The first (for the seed's sensors: the only) landmark."""
        return self.landmarks[0]

    def simple(self) -> bool:
        """One measurement model whenever it reports: a linear sensor, or one landmark
        always in view (the layouts the batched engines run)."""
        return not self.is_landmark or (len(self.landmarks) == 1 and self.max_range is None)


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
    control: Vector  # (u_r, u_l), rad/s, from t = 0
    initial_state: Vector
    initial_cov: Matrix
    sensors: tuple[SensorSpec, ...]
    filter: FilterSpec
    source: str = field(default="", compare=False)
    #: ``[[control.segments]]``: (start time t, the inputs from then on), t increasing
    segments: tuple[tuple[float, Vector], ...] = ()

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.motion.state_names

    @property
    def input_names(self) -> tuple[str, ...]:
        """The motion model's inputs: the record's ``u_*`` columns."""
        return ("u_r", "u_l")

    @property
    def measurement_names(self) -> tuple[str, ...]:
        """The union of the sensors' component names, in sensor order, each once (two
        landmark sensors share ``range``, ``bearing``)."""
        out: list[str] = []
        for s in self.sensors:
            out += [m for m in s.measurement_names if m not in out]
        return tuple(out)

    def measurement_columns(self, j: int) -> tuple[int, ...]:
        """Where sensor j's components sit among ``measurement_names``."""
        names = self.measurement_names
        return tuple(names.index(m) for m in self.sensors[j].measurement_names)

    @property
    def labelled(self) -> bool:
        """Whether the record has ``sensor`` and ``landmark`` columns (SPEC): more than
        one sensor, or a landmark list."""
        return len(self.sensors) > 1 or any(s.listed for s in self.sensors)

    def simple(self) -> bool:
        """Every sensor one model when it reports, the inputs held: what the batched
        engines run (anything else runs run by run)."""
        return not self.segments and all(s.simple() for s in self.sensors)

    def with_controls(self, u: NDArray[np.float64]) -> Scenario:
        """This scenario over len(u) steps with the inputs u (K, 2) as a schedule: the
        first as ``[control]``, a segment at t_(k-1) wherever step k's input changes
        (a driven session saved so that ``beliefsim run`` replays it)."""
        rows = u.tolist()
        segments = tuple(
            (k * self.dt, tuple(rows[k])) for k in range(1, len(rows)) if rows[k] != rows[k - 1]
        )
        return replace(self, steps=len(rows), control=tuple(rows[0]), segments=segments)

    def controls(self) -> NDArray[np.float64]:
        """The input of each step k = 1..K, (K, 2): the one in force at t_(k-1)."""
        u = np.tile(np.array(self.control, dtype=np.float64), (self.steps, 1))
        t_prev = np.arange(self.steps) * self.dt
        for t0, values in self.segments:
            # a start on the grid applies from that step on despite round-off in k dt
            u[t_prev >= t0 - 1e-9 * self.dt] = values
        return u

    def with_seed(self, seed: int) -> Scenario:
        return replace(self, seed=seed_value(seed, "seed"))

    # -- models ------------------------------------------------------------------

    def truth_motion(self) -> MotionModel:
        """The motion model the truth follows."""
        return _motion_model(self.motion, self.dt, np.array(self.motion.noise_cov))

    def truth_sensors(self) -> tuple[MeasurementModel, ...]:
        """The sensor models the measurements come from (a landmark sensor's first
        landmark: for the engines, which run ``simple()`` scenarios only)."""
        return tuple(m[0] for m in self.truth_models())

    def truth_models(self) -> tuple[tuple[MeasurementModel, ...], ...]:
        """Per sensor, one measurement model per landmark (a linear sensor: one)."""
        return tuple(_sensor_models(s, np.array(s.noise_cov)) for s in self.sensors)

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
        """The sensor models the filter assumes (its own R for each sensor; a landmark
        sensor's first landmark, as truth_sensors)."""
        return tuple(m[0] for m in self.filter_models())

    def filter_models(self) -> tuple[tuple[MeasurementModel, ...], ...]:
        """Per sensor, the filter's model of each landmark (its own R)."""
        f = self.filter
        return tuple(
            _sensor_models(s, f.measurement_noise_scale * np.array(R))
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
            elif s.listed:
                d["landmarks"] = [list(p) for p in s.landmarks]
            else:
                d["landmark"] = s.landmark
            if s.max_range is not None:
                d["max_range"] = s.max_range
            d["noise_cov"] = s.noise_cov
            sensors.append(d)
        control: dict[str, Any] = {"u_r": self.control[0], "u_l": self.control[1]}
        if self.segments:
            control["segments"] = [
                {"t": t0, **dict(zip(self.input_names, v, strict=True))} for t0, v in self.segments
            ]
        f = self.filter
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "steps": self.steps,
            "dt": self.dt,
            "motion": motion,
            "control": control,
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


def _sensor_models(s: SensorSpec, noise_cov: np.ndarray) -> tuple[MeasurementModel, ...]:
    if s.type == "linear":
        return (LinearSensor(np.array(s.C), noise_cov, names=s.names),)
    cls = {"range_bearing": RangeBearing, "range": RangeOnly, "bearing": BearingOnly}[s.type]
    return tuple(cls(np.array(p), noise_cov) for p in s.landmarks)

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

from beliefsim.models.base import MeasurementModel, MotionModel
from beliefsim.models.odometry import Augmented
from beliefsim.scenarios.build import motion_model, sensor_models
from beliefsim.scenarios.checks import Matrix, Vector, seed_value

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
    #: odometry: std of the distance per metre, of the turn per radian and per metre,
    #: and the floor (m, rad) of each interval (models/odometry.py)
    distance_noise: float = 0.0
    turn_noise: float = 0.0
    turn_per_metre: float = 0.0
    floor: Vector = (0.0, 0.0)
    #: odometry: estimate a heading-rate bias online (state turn_bias, rad/s) with this
    #: prior (mean, variance) and random walk ((rad/s)^2 per second); None: not estimated
    turn_bias_prior: Vector | None = None
    turn_bias_walk: float = 0.0
    #: below this speed (m/s) the turn read is the bias's alone (SLAM applies it; 0: never)
    turn_bias_still: float = 0.0
    #: linear: the state names (default x, y for two states, else s0, s1, ...), the input
    #: names (default u_r, u_l for a B of two columns), and whether noise_cov is the
    #: per-step covariance itself (``process_cov``) rather than Sigma_w on the velocity
    names: tuple[str, ...] = ()
    input_names: tuple[str, ...] | None = None
    per_step: bool = False
    #: python: the user's model object (None when read back from a record that only
    #: describes it), its angles, its name for messages, and the module:Class a scenario
    #: file named it by (scenarios/usercode.py; None: built by beliefsim.build_scenario)
    model: Any = field(default=None, compare=False)
    angular: tuple[bool, ...] = ()
    label: str = ""
    ref: Any = None

    @property
    def inputs(self) -> tuple[str, ...]:
        """The inputs u: the keys of ``[control]``, the columns of a controls CSV and
        (prefixed u_ where they are not already) of the record."""
        if self.input_names is not None:
            return self.input_names
        from beliefsim.scenarios.kinds import MOTION_KINDS

        return MOTION_KINDS[self.type].inputs

    @property
    def heading(self) -> bool:
        """The state is a pose [x, y, theta] (its kind says, scenarios/kinds)."""
        from beliefsim.scenarios.kinds import MOTION_KINDS

        return MOTION_KINDS[self.type].heading(self)

    @property
    def state_names(self) -> tuple[str, ...]:
        if self.names:
            return self.names
        if self.heading:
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
    #: a range sensor's known bias (m), added to every reading
    bias: float = 0.0
    #: estimate the bias online: an extra state bias_<j> with this prior (mean, variance)
    #: and random walk (variance per second); None: not estimated
    bias_prior: Vector | None = None
    bias_walk: float = 0.0
    #: estimate a range scale online: z = (1 + scale_<j>) |M - p| + bias, a state with
    #: this prior (mean, variance) and random walk (per second); None: not estimated
    scale_prior: Vector | None = None
    scale_walk: float = 0.0
    #: reject a measurement whose NIS exceeds the chi-square quantile of this probability
    gate: float | None = None
    #: SLAM: the filter is not given ``landmarks`` (the truth's map, used to simulate and
    #: to score) and places each landmark in its state from its own measurements
    estimate_landmarks: bool = False
    #: which landmark a measurement is of (scenarios/sensing.py, filters/association.py):
    #: known (the simulator's or the data's labels), nearest or jcbb, gated at the
    #: chi-square quantile of association_gate; with SLAM a measurement that fits no
    #: landmark even at new_landmark_gate starts a tentative landmark, placed once it is
    #: seen confirm_sightings times within confirm_within reports (decision 0022)
    association: str = "known"
    association_gate: float = 0.99
    new_landmark_gate: float = 0.9999
    confirm_sightings: int = 3
    confirm_within: int = 5
    #: simulated imperfections: the probability that a landmark in view is reported, the
    #: mean number of false reports per report (Poisson), the bearings seen [lo, hi] (rad)
    detection: float = 1.0
    clutter: float = 0.0
    field_of_view: Vector | None = None
    #: python: the user's model object (None when read back), its angles, its name
    #: and the module:Class it was named by (as MotionSpec's)
    model: Any = field(default=None, compare=False)
    angular: tuple[bool, ...] = ()
    label: str = ""
    ref: Any = None

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return LANDMARK_PARTS.get(self.type, self.names)

    @property
    def is_landmark(self) -> bool:
        """Its kind measures landmarks of a map (scenarios/kinds: ``SensorKind.landmark``)."""
        from beliefsim.scenarios.kinds import SENSOR_KINDS

        return SENSOR_KINDS[self.type].landmark

    @property
    def landmark(self) -> Vector:
        """The first (for the seed's sensors: the only) landmark."""
        return self.landmarks[0]

    @property
    def perfect(self) -> bool:
        """Every landmark in view reported, labelled, and nothing else (no detection,
        clutter, field_of_view or unknown association): what the numpy engine draws."""
        return (
            self.association == "known"
            and self.detection == 1.0
            and self.clutter == 0.0
            and self.field_of_view is None
        )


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
    #: SLAM: where the EKF's Jacobians are evaluated (filters.slam.JACOBIANS)
    jacobians: str = "standard"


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
    #: ``[data]``: recorded controls and measurements instead of the simulator
    data: Any = None
    #: initial.t: the time of the initial belief (a data run's start)
    initial_t: float = 0.0

    @property
    def bias_states(self) -> tuple[tuple[int, str], ...]:
        """(sensor index, state name) of each state a sensor estimates online, in sensor
        order: its bias (``bias_j``), then its scale (``scale_j``), j the sensor."""
        out: list[tuple[int, str]] = []
        for j, s in enumerate(self.sensors):
            if s.bias_prior is not None:
                out.append((j, f"bias_{j}"))
            if s.scale_prior is not None:
                out.append((j, f"scale_{j}"))
        return tuple(out)

    def _sensor_state(self, name: str) -> tuple[Vector, float]:
        """The prior and random walk of a sensor's state ``bias_<j>`` or ``scale_<j>``."""
        kind, j = name.split("_")
        s = self.sensors[int(j)]
        if kind == "bias":
            return s.bias_prior, s.bias_walk  # type: ignore[return-value]
        return s.scale_prior, s.scale_walk  # type: ignore[return-value]

    @property
    def motion_extra(self) -> tuple[str, ...]:
        """States the motion model estimates beyond its own (the odometry's turn_bias)."""
        return ("turn_bias",) if self.motion.turn_bias_prior is not None else ()

    @property
    def state_names(self) -> tuple[str, ...]:
        return (
            self.motion.state_names
            + self.motion_extra
            + tuple(name for _, name in self.bias_states)
        )

    @property
    def planar(self) -> bool:
        """The state starts with a position x, y (m): rmse_position_m and the world
        figures are in metres; otherwise they are over the first two states, whatever
        those are (the views label them by name)."""
        return self.state_names[:2] == ("x", "y")

    @property
    def pose(self) -> bool:
        """The state starts with a pose x, y, theta: the heading's RMSE is reported and
        the views draw the robot's heading (a pendulum's theta is no heading)."""
        return self.state_names[:3] == ("x", "y", "theta")

    @property
    def slam_sensor(self) -> int | None:
        """The index of the sensor whose landmarks the filter estimates (SLAM), or None."""
        return next((j for j, s in enumerate(self.sensors) if s.estimate_landmarks), None)

    def map_slots(self) -> int:
        """SLAM: how many landmarks the state has room for: the truth's map, or the
        data's labels of the SLAM sensor (0 without a SLAM sensor)."""
        j = self.slam_sensor
        if j is None or self.sensors[j].association != "known":
            return 0  # an unknown association: the filter makes room as it finds them
        n = len(self.sensors[j].landmarks)
        d = self.data
        if d is not None:
            mine = d.meas_landmark[d.meas_sensor == j]
            n = max(n, int(mine.max()) + 1 if len(mine) else 0)
        return n

    @property
    def input_names(self) -> tuple[str, ...]:
        """The motion model's inputs: the record's ``u_*`` columns."""
        return tuple(u if u.startswith("u_") else f"u_{u}" for u in self.motion.inputs)

    def initial_mean(self) -> NDArray[np.float64]:
        """initial.state, then each estimated bias's prior mean."""
        extra = [self._sensor_state(name)[0][0] for _, name in self.bias_states]
        turn = [self.motion.turn_bias_prior[0]] if self.motion.turn_bias_prior else []
        return np.array([*self.initial_state, *turn, *extra], dtype=np.float64)

    def initial_covariance(self) -> NDArray[np.float64]:
        """initial.cov, then each estimated bias's prior variance (independent)."""
        n = len(self.initial_state)
        out = np.zeros((len(self.state_names),) * 2)
        out[:n, :n] = self.initial_cov
        if self.motion.turn_bias_prior is not None:
            out[n, n] = self.motion.turn_bias_prior[1]
            n += 1
        for i, (_, name) in enumerate(self.bias_states):
            out[n + i, n + i] = self._sensor_state(name)[0][1]
        return out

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
        one sensor, a landmark list, SLAM or an unknown association."""
        return len(self.sensors) > 1 or self.truly_labelled or any(s.listed for s in self.sensors)

    @property
    def truly_labelled(self) -> bool:
        """Whether the record has a ``true_landmark`` column beside the filter's
        ``landmark``: SLAM (the filter numbers its own landmarks) or an unknown
        association (the filter says which landmark; the truth or the data's label is
        kept to score it)."""
        return any(s.estimate_landmarks or s.association != "known" for s in self.sensors)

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

    def truth_motion(self, dt: float | None = None) -> MotionModel:
        """The motion model the truth follows (over a step of dt, default the scenario's)."""
        return self._augment(
            motion_model(self.motion, dt or self.dt, np.array(self.motion.noise_cov))
        )

    def _augment(self, base: MotionModel) -> MotionModel:
        if self.motion.turn_bias_prior is not None:
            from beliefsim.models.turn_bias import TurnBiased

            base = TurnBiased(base, self.motion.turn_bias_walk, self.motion.turn_bias_still)  # type: ignore[arg-type]
        if not self.bias_states:
            return base
        names = tuple(name for _, name in self.bias_states)
        walk = tuple(self._sensor_state(name)[1] for _, name in self.bias_states)
        return Augmented(base, names, walk)

    def truth_sensors(self) -> tuple[MeasurementModel, ...]:
        """The sensor models the measurements come from (a landmark sensor's first
        landmark: what the compiled path, whose sensors have one, reads)."""
        return tuple(m[0] for m in self.truth_models())

    def truth_models(self) -> tuple[tuple[MeasurementModel, ...], ...]:
        """Per sensor, one measurement model per landmark (a linear sensor: one)."""
        return tuple(
            sensor_models(s, np.array(s.noise_cov), self._bias_index(j), self._scale_index(j))
            for j, s in enumerate(self.sensors)
        )

    def _bias_index(self, j: int) -> int | None:
        name = f"bias_{j}"
        return self.state_names.index(name) if name in self.state_names else None

    def _scale_index(self, j: int) -> int | None:
        name = f"scale_{j}"
        return self.state_names.index(name) if name in self.state_names else None

    def filter_motion(self, dt: float | None = None) -> MotionModel:
        """The motion model the filter assumes (its own, possibly mistuned, Sigma_w)."""
        f = self.filter
        return self._augment(
            motion_model(
                self.motion, dt or self.dt, f.process_noise_scale * np.array(f.process_noise_cov)
            )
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
            sensor_models(
                s,
                f.measurement_noise_scale * np.array(R),
                self._bias_index(j),
                self._scale_index(j),
            )
            for j, (s, R) in enumerate(zip(self.sensors, f.measurement_noise_cov, strict=True))
        )

    def carried_code(self) -> dict[str, bytes]:
        """The modules a record carries beside its scenario.toml (file name -> bytes):
        each model's module that was one .py file in the scenario file's folder."""
        refs = [self.motion.ref, *(s.ref for s in self.sensors)]
        return {r.carried: r.code for r in refs if r is not None and r.code is not None}

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as a TOML-ready dict; ``from_dict`` of it gives it back."""
        from beliefsim.scenarios.document import to_dict

        return to_dict(self)

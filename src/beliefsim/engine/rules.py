"""Which engine runs a scenario: rules on the inputs alone (decision 0016), each read from
the model-kind registry (scenarios/kinds: a kind's ``batched`` and ``lanes``), so that a
new kind says once where it runs.

- ``batched``: the numpy engine runs it, for the KF, EKF, UKF and PF alike: a simulated
  run (a schedule allowed) whose motion and sensors are batched kinds (landmark maps with
  max_range, range-only, bearing-only, a gate, a known or estimated range bias, a model
  written in Python that is there: not one read back from a record, which names it
  only), every sensor perfect (no missed detections, clutter, field of view or unknown
  association: those run run by run). A map the filter estimates runs batched with the
  EKF only (engine/slam_stack.py); UKF-SLAM runs run by run. Anything else runs run by
  run.
- ``lanes``: the compiled lanes' layouts: batched, and every sensor one model whenever it
  reports (a linear sensor, or one landmark always in view) with no gate, bias or map to
  estimate; ``engine.fast.supports`` adds the filter, the motion's kernel family and one
  sensor with the inputs held.
"""

from __future__ import annotations

from beliefsim.scenarios.kinds import kind_of, motion_kind_of
from beliefsim.scenarios.values import Scenario, SensorSpec


def sensor_batched(s: SensorSpec) -> bool:
    kind = kind_of(s)
    return kind.batched(s) and kind.runnable(s) and s.perfect


def batched(sc: Scenario) -> bool:
    """The numpy engine runs ``sc`` (module docstring)."""
    m = motion_kind_of(sc.motion)
    return (
        sc.data is None
        and m.batched(sc.motion)
        and m.runnable(sc.motion)
        and all(sensor_batched(s) for s in sc.sensors)
        and (sc.slam_sensor is None or sc.filter.type == "ekf")
    )


def sensor_lanes(s: SensorSpec) -> bool:
    """One measurement model whenever it reports, of a kind the lanes hold, with no gate,
    no bias and no map to estimate."""
    plain = (
        s.perfect
        and s.gate is None
        and s.bias == 0.0
        and s.bias_prior is None
        and s.scale_prior is None
        and not s.estimate_landmarks
    )
    one = not s.is_landmark or (len(s.landmarks) == 1 and s.max_range is None)
    return plain and one and bool(kind_of(s).lanes)


def lanes(sc: Scenario) -> bool:
    """Every sensor ``sensor_lanes``, in a batched scenario: what the compiled path takes
    (with the filter, the motion's kernel family and one sensor: ``engine.fast.supports``)."""
    return batched(sc) and all(sensor_lanes(s) for s in sc.sensors)

"""What a scenario asks the filter to estimate beyond the pose, in one place: the map
(SLAM: ``estimate_landmarks``, ``filter.jacobians``), a range sensor's scale, the
odometry's heading-rate bias. Each helper checks its keys and names the field."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from beliefsim.errors import ScenarioError
from beliefsim.scenarios.checks import fail, flag, number, string, vector
from beliefsim.scenarios.keys import Key, get
from beliefsim.scenarios.values import MotionSpec, SensorSpec

#: a range sensor's scale, estimated online
SCALE_KEYS = (
    Key("estimate_scale", "estimate a range scale online: z = (1 + scale_j) r + bias", False),
    Key("scale_prior", "its prior [mean, variance]", (0.0, 0.01), "= [0.0, 0.01] when estimated"),
    Key("scale_walk", "its random walk (variance per second)", 0.0),
)  # fmt: skip
#: the odometry's heading-rate bias, estimated online (models/turn_bias.py)
TURN_BIAS_KEYS = (
    Key("estimate_turn_bias", "estimate a heading-rate bias of the turn readings (state "
        "turn_bias)", False),
    Key("turn_bias_prior", "its prior [mean, variance] (rad/s)", (0.0, 1e-4),
        "= [0.0, 0.0001] when estimated"),
    Key("turn_bias_walk", "its random walk ((rad/s)² per second)", 0.0),
    Key("turn_bias_still", "below this speed (m/s) the turn read is the bias's alone", 0.0),
)  # fmt: skip


def scale_keys(t: Mapping[str, Any], path: str) -> dict[str, Any]:
    """A range sensor's scale estimated online: z = (1 + scale) r + bias."""
    if not flag(get(t, SCALE_KEYS, "estimate_scale"), f"{path}.estimate_scale"):
        for key in ("scale_prior", "scale_walk"):
            if key in t:
                raise ScenarioError(f"{path}.{key}", "expected estimate_scale = true beside it")
        return {}
    prior = vector(list(get(t, SCALE_KEYS, "scale_prior")), f"{path}.scale_prior", 2)
    if prior[1] <= 0:
        raise fail(f"{path}.scale_prior", "[mean, variance] with a variance > 0", prior)
    walk = number(get(t, SCALE_KEYS, "scale_walk"), f"{path}.scale_walk")
    if walk < 0:
        raise fail(f"{path}.scale_walk", "a variance per second >= 0", t["scale_walk"])
    return {"scale_prior": prior, "scale_walk": walk}


def turn_bias_keys(t: Mapping[str, Any]) -> dict[str, Any]:
    """The odometry's heading-rate bias keys (models/turn_bias.py)."""
    keys = TURN_BIAS_KEYS
    if not flag(get(t, keys, "estimate_turn_bias"), "motion.estimate_turn_bias"):
        for key in ("turn_bias_prior", "turn_bias_walk", "turn_bias_still"):
            if key in t:
                raise ScenarioError(f"motion.{key}", "expected estimate_turn_bias = true beside it")
        return {}
    prior = vector(list(get(t, keys, "turn_bias_prior")), "motion.turn_bias_prior", 2)
    if prior[1] <= 0:
        raise fail("motion.turn_bias_prior", "[mean, variance] with a variance > 0 (rad/s)", prior)
    walk = number(get(t, keys, "turn_bias_walk"), "motion.turn_bias_walk")
    if walk < 0:
        raise fail("motion.turn_bias_walk", "a variance per second >= 0", t["turn_bias_walk"])
    still = number(get(t, keys, "turn_bias_still"), "motion.turn_bias_still")
    if still < 0:
        raise fail("motion.turn_bias_still", "a speed >= 0 (m/s)", t["turn_bias_still"])
    return {"turn_bias_prior": prior, "turn_bias_walk": walk, "turn_bias_still": still}


def estimate_landmarks_key(t: Mapping[str, Any], path: str, kind: str) -> bool:
    from beliefsim.scenarios.kinds import SENSOR_KINDS

    on = flag(t.get("estimate_landmarks", False), f"{path}.estimate_landmarks")
    if on and SENSOR_KINDS[kind].slam_model is None:
        can = [k.name for k in SENSOR_KINDS.values() if k.slam_model is not None]
        raise ScenarioError(
            f"{path}.estimate_landmarks",
            f"expected a {' or '.join(can)} sensor (a {kind} sensor cannot place its "
            f"landmarks), got type {kind!r}",
        )
    return on


def slam_filter(
    t: Mapping[str, Any], kind: str, motion: MotionSpec, sensors: Sequence[SensorSpec]
) -> str:
    """``filter.jacobians``, and what SLAM needs of the filter (filters/slam.py)."""
    from beliefsim.filters.slam import JACOBIANS

    slam = [i for i, s in enumerate(sensors) if s.estimate_landmarks]
    jac = string(t.get("jacobians", "standard"), "filter.jacobians")
    if jac not in JACOBIANS:
        raise fail("filter.jacobians", f"one of {', '.join(JACOBIANS)}", jac)
    if not slam:
        if jac != "standard":
            raise ScenarioError(
                "filter.jacobians",
                f"expected standard without a sensor that builds the map (first_estimates is "
                f"for SLAM: estimate_landmarks = true), got {jac!r}",
            )
        return jac
    if len(slam) > 1:
        raise ScenarioError(
            f"sensors[{slam[1]}].estimate_landmarks",
            f"expected one sensor that builds the map, got sensors {slam[0]} and {slam[1]}",
        )
    if kind not in ("ekf", "ukf", "pf"):
        raise ScenarioError(
            "filter.type",
            f"expected ekf, ukf or pf (FastSLAM) with sensors[{slam[0]}].estimate_landmarks, "
            f"got {kind!r}",
        )
    if kind != "ekf" and jac != "standard":
        raise ScenarioError(
            "filter.jacobians",
            f'expected standard with filter.type = "{kind}" (first_estimates is the '
            f"EKF's Jacobians), got {jac!r}",
        )
    if kind != "ekf" and sensors[slam[0]].type == "bearing":
        raise ScenarioError(
            "filter.type",
            f"expected ekf with a bearing sensor that builds the map (its anchored, delayed "
            f"placement is written for the EKF), got {kind!r}",
        )
    if jac == "first_estimates" and motion.type not in ("diff_drive", "odometry", "se2"):
        raise ScenarioError(
            "filter.jacobians",
            "expected standard for motion of type "
            f"{motion.type!r} (first_estimates needs p' = p + R(theta) d(u): diff_drive, "
            "odometry or se2)",
        )
    return jac

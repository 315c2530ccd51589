"""``[motion] type = "odometry"``: a robot driven by its odometry's distance and turn over
each interval (models/odometry.py), the noise growing with both, and optionally a
heading-rate bias of the turn readings estimated online (models/turn_bias.py)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beliefsim.scenarios.checks import covariance, fail, number, vector
from beliefsim.scenarios.estimated import TURN_BIAS_KEYS, turn_bias_keys
from beliefsim.scenarios.keys import Key, check, get
from beliefsim.scenarios.kinds import MOTION_TYPE, MotionKind, register_motion
from beliefsim.scenarios.kinds.diff_drive import shape

if TYPE_CHECKING:
    from beliefsim.scenarios.values import MotionSpec


KEYS = (
    MOTION_TYPE,
    Key("noise_cov", "Sigma_w of the distance and turn noise (2 x 2)", ((1.0, 0.0), (0.0, 1.0))),
    Key("distance_noise", "sd of the distance per metre driven", 0.0),
    Key("turn_noise", "sd of the turn per radian turned", 0.0),
    Key("turn_per_metre", "sd of the turn per metre driven (rad/m)", 0.0),
    Key("floor", "the sd floor of each interval [m, rad]", (0.0, 0.0)),
    *TURN_BIAS_KEYS,
)  # fmt: skip


def parse(raw: Mapping[str, Any], root: Path | None) -> MotionSpec:
    from beliefsim.scenarios.values import MotionSpec

    t = check(raw, "motion", KEYS)
    vals = {}
    for key in ("distance_noise", "turn_noise", "turn_per_metre"):
        vals[key] = number(get(t, KEYS, key), f"motion.{key}")
        if vals[key] < 0:
            raise fail(f"motion.{key}", "a standard deviation >= 0", t[key])
    floor = vector(list(get(t, KEYS, "floor")), "motion.floor", 2)
    if min(floor) < 0:
        raise fail("motion.floor", "two standard deviations >= 0 (m, rad)", t["floor"])
    return MotionSpec(
        type="odometry",
        noise_cov=covariance(get(t, KEYS, "noise_cov"), "motion.noise_cov", 2),
        floor=floor,
        distance_noise=vals["distance_noise"],
        turn_noise=vals["turn_noise"],
        turn_per_metre=vals["turn_per_metre"],
        **turn_bias_keys(t),
    )


def table_of(m: MotionSpec) -> dict[str, Any]:
    d: dict[str, Any] = {
        "distance_noise": m.distance_noise,
        "turn_noise": m.turn_noise,
        "turn_per_metre": m.turn_per_metre,
        "floor": m.floor,
    }
    if m.turn_bias_prior is not None:
        d |= {
            "estimate_turn_bias": True,
            "turn_bias_prior": m.turn_bias_prior,
            "turn_bias_walk": m.turn_bias_walk,
            "turn_bias_still": m.turn_bias_still,
        }
    return d


def model(m: MotionSpec, dt: float, noise_cov: Any) -> Any:
    from beliefsim.models.odometry import Odometry

    return Odometry(
        dt, noise_cov, m.distance_noise, m.turn_noise, m.turn_per_metre,
        (m.floor[0], m.floor[1]),
    )  # fmt: skip


KIND = register_motion(MotionKind(
    name="odometry",
    parse=parse,
    table=table_of,
    model=model,
    describe=lambda m: "odometry (distance and turn)",
    inputs=("distance", "turn"),
    heading=lambda m: True,
    shape=shape,
    keys=KEYS,
))  # fmt: skip

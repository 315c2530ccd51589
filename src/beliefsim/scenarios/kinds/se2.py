"""``[motion] type = "se2"``: driven by SE(2) increments dx, dy, dtheta (the motion over
the interval in the robot's frame at its start), as a pose graph's odometry gives them;
``noise_cov`` is the increment's own 3 x 3 covariance (models/increments.py)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beliefsim.scenarios.checks import covariance
from beliefsim.scenarios.keys import Key, check
from beliefsim.scenarios.kinds import MOTION_TYPE, MotionKind, register_motion

if TYPE_CHECKING:
    from beliefsim.scenarios.values import MotionSpec


KEYS = (MOTION_TYPE, Key("noise_cov", "the increment's own covariance (3 x 3: dx, dy, dtheta)"))


def parse(raw: Mapping[str, Any], root: Path | None) -> MotionSpec:
    from beliefsim.scenarios.values import MotionSpec

    t = check(raw, "motion", KEYS)
    return MotionSpec(type="se2", noise_cov=covariance(t["noise_cov"], "motion.noise_cov", 3))


def model(m: MotionSpec, dt: float, noise_cov: Any) -> Any:
    from beliefsim.models.increments import Increments

    return Increments(dt, noise_cov)


def shape(raw: Mapping[str, Any]) -> MotionSpec:
    from beliefsim.scenarios.values import MotionSpec

    return MotionSpec(type="se2", noise_cov=((0.0,) * 3,) * 3)


KIND = register_motion(MotionKind(
    name="se2",
    parse=parse,
    table=lambda m: {},
    model=model,
    describe=lambda m: "SE(2) increments",
    inputs=("dx", "dy", "dtheta"),
    heading=lambda m: True,
    shape=shape,
    keys=KEYS,
))  # fmt: skip

"""``[motion] type = "diff_drive"``: the seed's differential drive, driven by its wheel
rates u_r, u_l (rad/s), its noise on the speed and turn rate (models/motion.py)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beliefsim.scenarios.checks import covariance, positive
from beliefsim.scenarios.keys import Key, check
from beliefsim.scenarios.kinds import MOTION_TYPE, MotionKind, register_motion

if TYPE_CHECKING:
    from beliefsim.scenarios.values import MotionSpec


KEYS = (
    MOTION_TYPE,
    Key("wheel_radius", "r (m)"),
    Key("wheelbase", "L (m), between the wheels"),
    Key("noise_cov", "Sigma_w of the speed and turn-rate noise (2 x 2)"),
)


def parse(raw: Mapping[str, Any], root: Path | None) -> MotionSpec:
    from beliefsim.scenarios.values import MotionSpec

    t = check(raw, "motion", KEYS)
    return MotionSpec(
        type="diff_drive",
        noise_cov=covariance(t["noise_cov"], "motion.noise_cov", 2),
        wheel_radius=positive(t["wheel_radius"], "motion.wheel_radius"),
        wheelbase=positive(t["wheelbase"], "motion.wheelbase"),
    )


def model(m: MotionSpec, dt: float, noise_cov: Any) -> Any:
    from beliefsim.models import DiffDrive

    return DiffDrive(m.wheel_radius, m.wheelbase, dt, noise_cov)


def shape(raw: Mapping[str, Any]) -> MotionSpec:
    from beliefsim.scenarios.values import MotionSpec

    zero2 = ((0.0, 0.0), (0.0, 0.0))
    return MotionSpec(type=str(raw["type"]), noise_cov=zero2, wheel_radius=1.0, wheelbase=1.0)


KIND = register_motion(MotionKind(
    name="diff_drive",
    parse=parse,
    table=lambda m: {"wheel_radius": m.wheel_radius, "wheelbase": m.wheelbase},
    model=model,
    describe=lambda m: f"differential drive: r = {m.wheel_radius:g} m, L = {m.wheelbase:g} m",
    inputs=("u_r", "u_l"),
    heading=lambda m: True,
    shape=shape,
    keys=KEYS,
    lanes="dd",
))  # fmt: skip

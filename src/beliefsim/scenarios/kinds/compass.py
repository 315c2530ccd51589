"""``type = "compass"``: the robot's heading, z = theta + n (a magnetometer, a gyro
compass). One file and its tests: the walk-through of docs/ARCHITECTURE.md ("Adding a
sensor") followed once."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from beliefsim.errors import ScenarioError
from beliefsim.scenarios.checks import covariance, gate, positive_int
from beliefsim.scenarios.keys import Key, check
from beliefsim.scenarios.kinds import EVERY, GATE, TYPE, SensorKind, gate_entry, register

if TYPE_CHECKING:
    from beliefsim.models.base import MeasurementModel
    from beliefsim.scenarios.values import MotionSpec, SensorSpec


KEYS = (TYPE, EVERY, Key("noise_cov", "[[variance]] of the heading reading (rad²)"), GATE)


def parse(
    raw: Mapping[str, Any], path: str, motion: MotionSpec, data_run: bool, root: Path | None
) -> SensorSpec:
    from beliefsim.scenarios.values import SensorSpec

    t = check(raw, path, KEYS)
    if not motion.heading:
        raise ScenarioError(
            f"{path}.type",
            "expected a motion model with a heading (diff_drive, odometry, se2) for compass",
        )
    return SensorSpec(
        type="compass",
        every=positive_int(t["every"], f"{path}.every"),
        noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", 1),
        names=("heading",),
        angular=(True,),
        gate=gate(t["gate"], f"{path}.gate") if "gate" in t else None,
    )


def models(
    spec: SensorSpec, noise_cov: Any, bias_state: int | None, scale_state: int | None
) -> tuple[MeasurementModel, ...]:
    from beliefsim.models.compass import Compass

    return (Compass(noise_cov),)


KIND = register(SensorKind(
    name="compass",
    parse=parse,
    table=gate_entry,
    models=models,
    describe=lambda s: f"compass (heading), sd {s.noise_cov[0][0] ** 0.5:g} rad",
    keys=KEYS,
))  # fmt: skip

"""``type = "linear"``: z = C x + n (the seed's q1 and q2a sensor)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.scenarios.checks import covariance, fail, gate, matrix, positive_int, string, table
from beliefsim.scenarios.kinds import SensorKind, gate_entry, register

if TYPE_CHECKING:
    from beliefsim.models.base import MeasurementModel
    from beliefsim.scenarios.values import MotionSpec, SensorSpec


def parse(
    raw: Mapping[str, Any], path: str, motion: MotionSpec, data_run: bool, root: Path | None
) -> SensorSpec:
    from beliefsim.scenarios.values import SensorSpec

    n = motion.n
    t = table(raw, path, ("type", "every", "C", "noise_cov"), ("names", "gate"))
    C = matrix(t["C"], f"{path}.C", (None, n))
    m = len(C)
    default = motion.state_names[:m] if m <= n else tuple(f"z{i}" for i in range(m))
    names_raw = t.get("names", list(default))
    if not isinstance(names_raw, list) or len(names_raw) != m:
        raise fail(f"{path}.names", f"a list of {m} names", names_raw)
    names = tuple(string(v, f"{path}.names[{i}]") for i, v in enumerate(names_raw))
    for i, v in enumerate(names):
        if not v.isidentifier():
            raise fail(f"{path}.names[{i}]", "a name of letters, digits and _", v)
        if v in names[:i]:
            raise fail(f"{path}.names[{i}]", "names distinct within the sensor", v)
    return SensorSpec(
        type="linear",
        every=positive_int(t["every"], f"{path}.every"),
        noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m),
        C=C,
        names=names,
        gate=gate(t["gate"], f"{path}.gate") if "gate" in t else None,
    )


def models(
    spec: SensorSpec, noise_cov: Any, bias_state: int | None, scale_state: int | None
) -> tuple[MeasurementModel, ...]:
    from beliefsim.models import LinearSensor

    return (LinearSensor(np.array(spec.C), noise_cov, names=spec.names),)


KIND = register(SensorKind(
    name="linear",
    parse=parse,
    table=lambda s: {"C": s.C, "names": list(s.names)} | gate_entry(s),
    models=models,
    describe=lambda s: f"linear C = {[list(r) for r in s.C]}",
))  # fmt: skip

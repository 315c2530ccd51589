"""``type = "python"`` tables: a model written in Python, in one of two forms.

Named (what a user writes, ``scenarios.usercode``)::

    [motion]
    type = "python"
    model = "pendulum_models:Pendulum"   # from the scenario file's folder, then sys.path
    params = { dt = 0.01, g = 9.81 }     # keyword arguments of the class

The class gives the names, angles and noise (``beliefsim.models.python`` says what it
provides); the record's scenario.toml names the same module, class and params.

Described (what a record of ``beliefsim.build_scenario`` writes): the model's label,
names, inputs, angles and noise, but not its code; such a record reads back and plots,
and cannot be rerun.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from beliefsim.scenarios import usercode
from beliefsim.scenarios.checks import covariance, fail, positive_int, string, table
from beliefsim.scenarios.keys import Key, check
from beliefsim.scenarios.values import MotionSpec, SensorSpec

MODEL = Key("model", "module:Class, imported from the scenario file's folder, then the "
          "Python path")  # fmt: skip
PARAMS = Key("params", "the class's keyword arguments", {})
#: the named forms' keys (beliefsim keys lists them)
MOTION_KEYS = (Key("type", "the motion model's kind"), MODEL, PARAMS)
SENSOR_KEYS = (
    Key("type", "the sensor's kind"), Key("every", "reports every N steps (not in a data run)"),
    MODEL, PARAMS,
    Key("gate", "reject a measurement whose NIS exceeds the chi-square quantile of this "
        "probability", None),
)  # fmt: skip


def named(raw: Mapping[str, Any]) -> bool:
    """The table names its class (``module:Class``, with or without params)."""
    return "params" in raw or ":" in str(raw.get("model", ""))


def named_motion(raw: Mapping[str, Any], root: Path | None) -> MotionSpec:
    t = check(raw, "motion", MOTION_KEYS)
    ref, obj = usercode.load(t["model"], t.get("params"), root, "motion")
    names = usercode.names(obj, ref, "state_names", "motion")
    inputs = usercode.names(obj, ref, "input_names", "motion", default=())
    return MotionSpec(
        type="python", noise_cov=usercode.matrix(obj, ref, "motion"), names=names,
        input_names=inputs, angular=usercode.flags(obj, ref, len(names), "motion"),
        label=ref.where, model=obj, ref=ref,
    )  # fmt: skip


def named_sensor(raw: Mapping[str, Any], path: str, root: Path | None, gate: Any) -> SensorSpec:
    t = check(raw, path, SENSOR_KEYS)
    ref, obj = usercode.load(t["model"], t.get("params"), root, path)
    names = usercode.names(obj, ref, "names", path)
    return SensorSpec(
        type="python", every=positive_int(t["every"], f"{path}.every"),
        noise_cov=usercode.matrix(obj, ref, path), names=names,
        angular=usercode.flags(obj, ref, len(names), path), label=ref.where, model=obj, ref=ref,
        gate=gate(t["gate"], f"{path}.gate") if "gate" in t else None,
    )  # fmt: skip


def described_motion(raw: Mapping[str, Any], names_of: Any) -> MotionSpec:
    t = table(raw, "motion", ("type", "model", "names", "inputs", "angular", "noise_cov"))
    names = names_of(t, "motion.names", len(t["names"]) if isinstance(t["names"], list) else 0, ())
    inputs = names_of(
        t, "motion.inputs", len(t["inputs"]) if isinstance(t["inputs"], list) else 0, ()
    )
    ang = t["angular"]
    if (
        not isinstance(ang, list)
        or len(ang) != len(names)
        or not all(isinstance(a, bool) for a in ang)
    ):
        raise fail("motion.angular", f"{len(names)} booleans", ang)
    cov_raw = t["noise_cov"]
    nw = len(cov_raw) if isinstance(cov_raw, list | tuple) else 0
    return MotionSpec(
        type="python", noise_cov=covariance(cov_raw, "motion.noise_cov", nw), names=names,
        input_names=inputs, angular=tuple(ang), label=string(t["model"], "motion.model"),
    )  # fmt: skip


def described_sensor(raw: Mapping[str, Any], path: str, names_of: Any, gate: Any) -> SensorSpec:
    t = table(raw, path, ("type", "every", "model", "names", "angular", "noise_cov"), ("gate",))
    m = len(t["names"]) if isinstance(t["names"], list) else 0
    names = names_of(t, f"{path}.names", m, ())
    ang = t["angular"]
    if not isinstance(ang, list) or len(ang) != m or not all(isinstance(a, bool) for a in ang):
        raise fail(f"{path}.angular", f"{m} booleans", ang)
    return SensorSpec(
        type="python", every=positive_int(t["every"], f"{path}.every"),
        noise_cov=covariance(t["noise_cov"], f"{path}.noise_cov", m), names=names,
        angular=tuple(ang), label=string(t["model"], f"{path}.model"),
        gate=gate(t["gate"], f"{path}.gate") if "gate" in t else None,
    )  # fmt: skip

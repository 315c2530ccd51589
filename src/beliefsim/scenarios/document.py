"""A resolved scenario as the document it was read from (TOML-ready): what records
write as scenario.toml, and what ``from_dict`` reads back to the same scenario."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from beliefsim.filters import registry
from beliefsim.scenarios.kinds import MOTION_KINDS, SENSOR_KINDS

if TYPE_CHECKING:
    from beliefsim.scenarios.values import Scenario


def to_dict(sc: Scenario) -> dict[str, Any]:
    """The resolved scenario as a TOML-ready dict; ``from_dict`` of it gives it back."""
    m = sc.motion
    mkind = MOTION_KINDS[m.type]  # scenarios/kinds: what each kind writes
    motion: dict[str, Any] = {"type": m.type} | mkind.table(m)
    if mkind.writes_noise(m):
        motion["process_cov" if m.per_step else "noise_cov"] = m.noise_cov
    sensors = []
    for s in sc.sensors:
        kind = SENSOR_KINDS[s.type]  # scenarios/kinds: what each kind writes
        d: dict[str, Any] = {"type": s.type, "every": s.every} | kind.table(s)
        if sc.data is not None:
            del d["every"]
        if kind.writes_noise(s):
            d["noise_cov"] = s.noise_cov
        sensors.append(d)
    control: dict[str, Any] = dict(zip(m.inputs, sc.control, strict=True))
    if sc.segments:
        control["segments"] = [
            {"t": t0, **dict(zip(m.inputs, v, strict=True))} for t0, v in sc.segments
        ]
    f = sc.filter
    head: dict[str, Any] = {
        "name": sc.name,
        "description": sc.description,
        "seed": sc.seed,
        "steps": sc.steps,
        "dt": sc.dt,
    }
    if sc.data is not None:  # steps come from the controls file
        del head["steps"]
        head["data"] = sc.data.to_dict()
    return head | {
        "motion": motion,
        "control": control,
        "initial": {"state": sc.initial_state, "cov": sc.initial_cov}
        | ({"t": sc.initial_t} if sc.initial_t else {}),
        "filter": {
            "type": f.type,
            "process_noise_scale": f.process_noise_scale,
            "measurement_noise_scale": f.measurement_noise_scale,
            "process_noise_cov": f.process_noise_cov,
            "measurement_noise_cov": list(f.measurement_noise_cov),
            "smooth": f.smooth,
            **({"jacobians": f.jacobians} if sc.slam_sensor is not None else {}),
            **{
                k: (int(v) if registry.options(f.type)[k].kind == "int" else v) for k, v in f.params
            },
        },
        "sensors": sensors,
    }

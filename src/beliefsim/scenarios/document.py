"""A resolved scenario as the document it was read from (TOML-ready): what records
write as scenario.toml, and what ``from_dict`` reads back to the same scenario."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from beliefsim.filters import registry
from beliefsim.scenarios.kinds import SENSOR_KINDS

if TYPE_CHECKING:
    from beliefsim.scenarios.values import Scenario


def to_dict(sc: Scenario) -> dict[str, Any]:
    """The resolved scenario as a TOML-ready dict; ``from_dict`` of it gives it back."""
    m = sc.motion
    motion: dict[str, Any] = {"type": m.type}
    if m.type == "linear":
        if m.names:
            motion["names"] = list(m.names)
        if m.B:
            motion["B"] = m.B
        p = len(m.B[0]) if m.B else 0
        if m.B and m.input_names != (
            ("u_r", "u_l") if p == 2 else tuple(f"u{i}" for i in range(p))
        ):
            motion["inputs"] = list(m.input_names or ())
        motion = {"type": m.type, "A": m.A} | {k: v for k, v in motion.items() if k != "type"}
    elif m.ref is not None:  # named by module:Class: the class gives the rest
        motion |= {"model": m.ref.name, "params": m.ref.params}
    elif m.type == "python":
        motion |= {
            "model": m.label,
            "names": list(m.names),
            "inputs": list(m.inputs),
            "angular": list(m.angular),
        }
    elif m.type == "odometry":
        motion |= {
            "distance_noise": m.distance_noise,
            "turn_noise": m.turn_noise,
            "turn_per_metre": m.turn_per_metre,
            "floor": m.floor,
        }
        if m.turn_bias_prior is not None:
            motion |= {
                "estimate_turn_bias": True,
                "turn_bias_prior": m.turn_bias_prior,
                "turn_bias_walk": m.turn_bias_walk,
                "turn_bias_still": m.turn_bias_still,
            }
    elif m.type == "diff_drive":
        motion |= {"wheel_radius": m.wheel_radius, "wheelbase": m.wheelbase}
    if m.ref is None:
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

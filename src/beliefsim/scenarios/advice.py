"""Warnings about a valid scenario that will surprise its user (``beliefsim validate``).

Not errors: the scenario runs. A sensor that never reports leaves the filter
predicting only; a run that takes minutes deserves a word before it starts.
"""

from __future__ import annotations

from beliefsim.scenarios.values import Scenario

#: Filter time per step (s) on the 2-core development machine, from `beliefsim compare`
#: (docs/guide/seed-scenarios.md, "Filters side by side"); the PF's per particle.
#: Estimates, for warnings only.
SECONDS_PER_STEP = {"kf": 6e-6, "ekf": 9e-6, "ukf": 8e-5}
PF_SECONDS_PER_PARTICLE_STEP = 1.4e-7
#: One run longer than this gets a warning.
LONG_RUN_S = 60.0


def run_seconds(sc: Scenario) -> float:
    """A rough estimate of one run's filtering time (s)."""
    if sc.filter.type == "pf":
        per_step = PF_SECONDS_PER_PARTICLE_STEP * sc.filter_params.get("particles", 1000.0)
    else:
        per_step = SECONDS_PER_STEP.get(sc.filter.type, 1e-4)
    return sc.steps * per_step


def warnings_of(sc: Scenario) -> list[str]:
    """One line per surprise: the field, what it means for the run."""
    out = []
    for i, s in enumerate(sc.sensors):
        if s.every > sc.steps:
            out.append(
                f"sensors[{i}].every: {s.every} is more than steps ({sc.steps}): this sensor "
                "never reports, so the filter never updates from it"
            )
    if sc.sensors and all(s.every > sc.steps for s in sc.sensors):
        out.append("sensors: no sensor reports within the run: the filter only predicts")
    end = sc.steps * sc.dt
    for i, (t0, _) in enumerate(sc.segments):
        if sc.data is None and t0 >= end:
            out.append(
                f"control.segments[{i}].t: {t0:g} s is not before the run ends ({sc.steps} "
                f"steps of {sc.dt:g} s = {end:g} s): its inputs are never applied"
            )
    t = run_seconds(sc)
    if t > LONG_RUN_S:
        out.append(
            f"steps: {sc.steps} steps of the {sc.filter.type} filter take about {t / 60:.0f} "
            "minutes for one run here (and that times --runs for mc)"
        )
    return out

"""The report of run records: scenario, summary, verdicts, figures, every update.

Every number comes from the records (summary.json and the arrays of steps.csv);
the state verdict of a simulated record comes from a Monte Carlo batch of its
scenario, named with the command that reproduces it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.engine import rules
from beliefsim.metrics import chi2_band
from beliefsim.record.model import PREDICT, RunRecord
from beliefsim.reporting.document import Cell, Section, Table
from beliefsim.reporting.updates import updates_sections
from beliefsim.scenarios.kinds import MOTION_KINDS, SENSOR_KINDS
from beliefsim.scenarios.values import Scenario

if TYPE_CHECKING:
    pass


def scenario_table(scenarios: Sequence[tuple[str, Scenario]]) -> Table:
    t = Table("scenario", "The scenario", ["parameter"] + [lab for lab, _ in scenarios])
    rows: dict[str, list[Cell]] = {}

    def put(name: str, values: list[Cell]) -> None:
        rows.setdefault(name, []).extend(values)

    for _, sc in scenarios:
        m = sc.motion
        put("scenario", [sc.name])
        put("seed", [sc.seed])
        put("filter", [sc.filter.type])
        put("steps (T each)", [f"{sc.steps} × {sc.dt:g} s = {sc.steps * sc.dt:g} s"])
        put("motion", [_motion_line(sc)])
        put("truth Σw", [str([list(r) for r in m.noise_cov])])
        f = sc.filter
        put("filter Σw", [f"{f.process_noise_scale:g} × {[list(r) for r in f.process_noise_cov]}"])
        ctl = ", ".join(f"{v:g}" for v in sc.control) or "none"
        if sc.segments:
            ctl += f", then {len(sc.segments)} segments from t = {sc.segments[0][0]:g} s"
        put(f"controls ({', '.join(m.inputs)})" if m.inputs else "controls", [ctl])
        put("initial state, P0", [f"{list(sc.initial_state)}, {[list(r) for r in sc.initial_cov]}"])
        for j, s in enumerate(sc.sensors):
            what = SENSOR_KINDS[s.type].describe(s)  # scenarios/kinds: its own words
            put(
                f"sensor {j}",
                [f"{what}, every {s.every} steps, R = {[list(r) for r in s.noise_cov]}"],
            )
            R = f.measurement_noise_cov[j]
            put(
                f"filter R (sensor {j})",
                [f"{f.measurement_noise_scale:g} × {[list(r) for r in R]}"],
            )
    t.rows = [[name, *vals] for name, vals in rows.items()]
    return t


def _summary_table(records: Sequence[tuple[str, RunRecord, dict[str, Any]]]) -> Table:
    t = Table(
        "summary",
        "Summary numbers (from summary.json)",
        ["quantity"] + [lab for lab, _, _ in records],
    )
    keys = [
        ("RMSE position (m)", "rmse_position_m"),
        ("RMSE heading (rad)", "rmse_heading_rad"),
        ("mean NEES", "mean_nees"),
        ("NEES dof n", "nees_dof"),
        ("mean NIS", "mean_nis"),
        ("updates applied", "updates_applied"),
        ("updates skipped", "updates_skipped"),
    ]
    if any("landmarks_estimated" in s for _, _, s in records):  # SLAM (record/summary.py)
        keys += [
            ("landmarks estimated", "landmarks_estimated"),
            ("map RMSE (m)", "map_rmse_m"),
            ("mean NEES of robot and map", "mean_nees_map"),
            ("Jacobians", "jacobians"),
        ]
    for name, key in keys:
        t.rows.append([name, *[s.get(key) for _, _, s in records]])
    for name, key in (
        ("trace(P) before update", "trace_before"),
        ("trace(P) after update", "trace_after"),
        ("95% area before (m²)", "area_before_m2"),
        ("95% area after (m²)", "area_after_m2"),
    ):
        t.rows.append(
            [f"{name}, mean", *[s["covariance_change"][key]["mean"] for _, _, s in records]]
        )
    return t


def _motion_line(sc: Scenario) -> str:
    return MOTION_KINDS[sc.motion.type].describe(sc.motion)


#: Runs of the Monte Carlo check behind a one-run report's state verdict: the batched
#: engine's filters cost a fraction of a second (KF, EKF) or a few seconds (UKF); the PF
#: runs one by one.
STATE_CHECK_RUNS = {"kf": 1000, "ekf": 1000, "ukf": 1000, "pf": 40}
#: ... and a SLAM record's (the numpy engine runs them about 10x faster than one by one)
SLAM_CHECK_RUNS = 200


def state_check_runs(rec: RunRecord) -> int:
    """How many runs the report's state verdict uses for ``rec`` (0: none can be made)."""
    sc = rec.scenario
    if sc.data is not None:
        return 0  # recorded data: no batch of runs to draw (the report says so)
    if not MOTION_KINDS[sc.motion.type].runnable(sc.motion):
        return 0  # a model written in Python, read back without its code
    steered = not np.array_equal(rec.u[rec.event == PREDICT], sc.controls())
    runs = STATE_CHECK_RUNS.get(sc.filter.type, 100)
    if sc.slam_sensor is not None:  # a state of 2 L + 3 entries: a second a run, not 1e-4 s
        runs = min(runs, SLAM_CHECK_RUNS)
    # a layout the batched engines do not run goes run by run (as the PF does)
    return 0 if steered else runs if rules.batched(sc) else min(runs, STATE_CHECK_RUNS["pf"])


def _state_verdict(rec: RunRecord, path: Path, runs: int, quiet: bool) -> tuple[Table, str]:
    """The state verdict of a simulated record: a Monte Carlo batch of its scenario.

    One run's NEES is correlated in time and has no chi-square band, so one record
    cannot say whether the filter's P matches its errors; ``runs`` runs of the same
    scenario (the record's seed as the batch seed, the numpy engine) can.
    """
    from beliefsim.engine.driver import monte_carlo
    from beliefsim.progress import Progress

    sc = rec.scenario
    t = Table(
        "state-verdict",
        "Verdict on the state, from a Monte Carlo batch of this scenario",
        ["statistic", "value", "expected", "95% lower", "95% upper", "runs", "verdict"],
    )
    if runs <= 0:
        t.rows.append(
            ["time-averaged NEES", None, len(sc.state_names), None, None, 0, "not judged"]
        )
        if not MOTION_KINDS[sc.motion.type].runnable(sc.motion):
            return t, (
                "The state is not judged here: the record's models were written in Python, "
                "and a record keeps their names, not their code (run "
                "beliefsim.monte_carlo on the scenario you built)."
            )
        if sc.data is not None:
            return t, (
                "The state is not judged: this record filters recorded data, one log with one "
                "truth, so there is no batch of runs to judge its covariance by (the NIS "
                "below still tests its innovations)."
            )
        return t, (
            "The state is not judged: this record was steered (`beliefsim drive`), so a Monte "
            "Carlo batch of its scenario is not the same experiment."
        )
    label = f"report: {runs} runs of {sc.name} {sc.filter.type}"
    with Progress(runs, "runs", label=label, quiet=quiet) as bar:
        result = monte_carlo(sc, runs, sc.seed, engine="numpy", on_chunk=bar.advance)
    v = result.verdict
    n = len(sc.state_names)
    lo, hi = v.get("ci95", (None, None))
    t.rows.append(["time-averaged NEES", v.get("value"), n, lo, hi, runs, v["verdict"]])
    said = str(v.get("words", v["verdict"]))
    if said.startswith(v["verdict"]):
        said = said[len(v["verdict"]) :]
    words = (
        f"State: **{v['verdict']}**{said}. Judged from {runs} "
        f"simulated runs of this scenario (`beliefsim mc {path / 'scenario.toml'} --runs {runs} "
        f"--seed {sc.seed}` gives the same numbers), not from this one run: one run's NEES "
        "(its mean here in the summary) is correlated in time and has no chi-square band."
    )
    m = result.map_verdict
    if m is not None:  # SLAM: the robot and its map together (record/mc.py)
        lo, hi = m.get("ci95", (None, None))
        t.rows.append(["time-averaged NEES of robot and map per dof", m.get("value"), 1, lo, hi,
                       runs, m["verdict"]])  # fmt: skip
        words += f" Robot and map together: **{m['verdict']}** ({m.get('words', '')})."
    return t, words


def _verdict_one_run(rec: RunRecord) -> tuple[Table, str]:
    """NIS over the updates of one run: innovations of a consistent filter are white,
    so the sum over U updates is chi2(U m) and the mean NIS has a chi-square band.

    This judges the innovations only: a filter can pass it and still be overconfident
    in its state (q2b's EKF), which is why the state verdict is a Monte Carlo batch."""
    ups = rec.updates()
    nis = rec.nis[ups]
    nis = nis[np.isfinite(nis)]
    m = len(rec.scenario.sensors[0].measurement_names) if rec.scenario.sensors else 0
    t = Table(
        "verdict",
        "The innovations of this run (NIS)",
        ["statistic", "value", "expected", "95% lower", "95% upper", "updates", "verdict"],
    )
    if len(nis) == 0 or m == 0:
        t.rows.append(["mean NIS", None, None, None, None, 0, "undetermined"])
        return t, "No update was applied: no verdict."
    U = len(nis)
    lo, hi = chi2_band(m, U)
    mean = float(nis.mean())
    word = "consistent" if lo <= mean <= hi else ("overconfident" if mean > hi else "pessimistic")
    t.rows.append(["mean NIS", mean, m, lo, hi, U, word])
    inside = "inside" if lo <= mean <= hi else "outside"
    words = (
        f"Innovations: the mean NIS over {U} updates is {mean:.3f}, {inside} the band "
        f"[{lo:.3f}, {hi:.3f}] that holds a consistent filter's with 95% probability "
        f"(chi-square({U}·{m})/{U}): the innovations look {word}. This tests what the filter "
        "predicts one measurement ahead, not its state covariance."
    )
    return t, words


def _steady_state_section(rec: RunRecord) -> Section | None:
    from beliefsim.analysis.riccati import lifted_steady_state
    from beliefsim.errors import ModelError

    try:
        prior, post = lifted_steady_state(rec.scenario)
    except ModelError:
        return None
    ups = rec.updates()
    last = int(ups[-1])
    names = rec.state_names
    t = Table(
        "steady-state",
        "Converged covariances against the Riccati solution of the lifted system",
        ["entry", "P- recorded (last update)", "P- Riccati", "P+ recorded", "P+ Riccati"],
    )
    for a in range(len(names)):
        for b in range(a, len(names)):
            t.rows.append(
                [
                    f"P_{names[a]}_{names[b]}",
                    float(rec.cov[last - 1, a, b]),
                    float(prior[a, b]),
                    float(rec.cov[last, a, b]),
                    float(post[a, b]),
                ]
            )
    err = max(
        float(np.abs(rec.cov[last - 1] - prior).max()), float(np.abs(rec.cov[last] - post).max())
    )
    return Section(
        "Periodic steady state (linear time-invariant scenario)",
        text=[
            f"The covariance converges to a periodic steady state: the prior just before the last "
            f"update and the posterior just after it equal the solution of the discrete algebraic "
            f"Riccati equation of the {rec.scenario.sensors[0].every}-step lifted system to "
            f"{err:.1e} (largest entry difference)."
        ],
        tables=[t],
    )


# --------------------------------------------------------------------------- builders


def build_runs(ps: list[Path], quiet: bool = True) -> tuple[str, list[Section]]:
    from beliefsim.record.reader import load_run
    from beliefsim.viz.plots import labels_for, render_all

    loaded = [(load_run(p), p) for p in ps]
    recs = [(lab, r, p) for (lab, r), (_, p) in zip(labels_for(loaded), loaded, strict=True)]
    summaries = []
    for lab, r, p in recs:
        summaries.append((lab, r, json.loads((p / "summary.json").read_text("utf-8"))))
    labelled = [(lab, r) for lab, r, _ in recs]
    sc = recs[0][1].scenario
    title = f"beliefsim report: {sc.name}, seed {sc.seed}" + (
        f", {len(recs)} records" if len(recs) > 1 else ""
    )
    intro = Section("Scenario", tables=[scenario_table([(lab, r.scenario) for lab, r in labelled])])
    summary = Section("Summary", tables=[_summary_table(summaries)])
    verdicts = Section("Verdict")
    for i, (lab, r, p) in enumerate(recs):
        for t, words in (
            _state_verdict(r, p, state_check_runs(r), quiet),
            _verdict_one_run(r),
        ):
            if len(recs) > 1:
                t.id = f"{t.id}-{i}"
                t.caption += f" — {lab}"
                words = f"{lab}: {words}"
            verdicts.tables.append(t)
            verdicts.text.append(words)
    from beliefsim.progress import Progress
    from beliefsim.viz.plots import FIGURES

    figs = Section("Figures")
    with Progress(len(FIGURES) + len(labelled), "figures", "report", quiet) as bar:
        figs.figures = list(render_all(labelled, "png", on_figure=bar.advance).items())
        sections = [intro, summary, verdicts, figs]
        ss = _steady_state_section(recs[0][1])
        if ss is not None:
            sections.append(ss)
        for i, (lab, r) in enumerate(labelled):
            sections.append(updates_sections(i, lab, r))
            bar.advance()
    return title, sections

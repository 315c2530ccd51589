"""Every number of the README's and the docs' findings, recomputed by the command they
name.

The README may say no more than was measured: each figure below is computed
here (seeded, so exact) and must appear in the README as written (whitespace
folded). A figure that takes minutes (the UKF and PF batches, costs per step)
comes from `make bench` (bench/readme_figures.py) instead and says so there.
Monte Carlo batches use the numpy engine; the compiled one agrees to 1e-10.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from beliefsim.analysis.updates import effect_statistics, update_effects
from beliefsim.comparison import run_filters, scenario_for
from beliefsim.engine.driver import monte_carlo
from beliefsim.record.mc import MonteCarloResult
from beliefsim.record.summary import summarize
from beliefsim.scenarios import load
from beliefsim.sim import run
from conftest import ROOT, doc_pages, docs_text, preset_run

README = docs_text()  # the README and the docs site's pages


BEARING = ['sensors[0].type="bearing"', "sensors[0].noise_cov=[[0.0003]]"]


def says(phrase: str) -> None:
    assert phrase in README, f"the README or docs/ should say (as measured now):\n{phrase}"


@cache
def mc(name: str, runs: int, *overrides: str) -> MonteCarloResult:
    """`beliefsim mc NAME --runs RUNS --seed 0 [--set ...]`."""
    return monte_carlo(load(name, list(overrides)), runs, 0, engine="numpy")


def test_what_a_run_of_each_preset_shows() -> None:
    """`make demo`: `beliefsim run NAME --seed 7`."""
    s = {n: summarize(run(load(n, seed=7))) for n in ("q1", "q2a", "q2b")}
    says(
        f"Position RMSE {s['q1']['rmse_position_m']:.2f} m, mean NEES "
        f"{s['q1']['mean_nees']:.2f} for n = 2."
    )
    says(
        f"Position RMSE {s['q2a']['rmse_position_m']:.2f} m, heading RMSE "
        f"{s['q2a']['rmse_heading_rad']:.3f} rad."
    )
    says(
        f"Position RMSE {s['q2b']['rmse_position_m']:.1f} m, heading RMSE "
        f"{s['q2b']['rmse_heading_rad']:.2f} rad"
    )


def test_what_a_measurement_does_table() -> None:
    """`beliefsim report out/NAME` of the seed-7 records: statistics over the updates."""
    for name, label in (("q1", "q1 (KF)"), ("q2a", "q2a (EKF)"), ("q2b", "q2b (EKF)")):
        effects = update_effects(run(load(name, seed=7)))
        st = effect_statistics(effects)
        tb, ta = st["trace before"]["mean"], st["trace after"]["mean"]
        tr, ar = st["trace reduction (%)"]["mean"], st["area reduction (%)"]
        row = (
            f"| {label} | {len(effects)} | {tb:.3g} -> {ta:.3g} (-{tr:.1f}%) | "
            f"{ar['mean']:.1f}% ({ar['min']:.1f} to {ar['max']:.1f}%) | "
            f"{st['mean moved (m)']['mean']:.2f} m"
        )
        if name != "q2b":  # the way toward a position fix; q2b's sensor gives none
            row += f", {100 * st['fraction of the way to the measurement']['mean']:.0f}% of the way"
        says(row + " |")


@pytest.mark.parametrize(
    ("name", "label", "words"),
    [
        ("q1", "q1 (KF)", "consistent"),
        ("q2a", "q2a (EKF)", "overconfident by 1%"),
        ("q2b", "q2b (EKF)", "**overconfident** in the state, calibrated in the innovations"),
    ],
)
def test_consistency_table(name: str, label: str, words: str) -> None:
    """`beliefsim mc NAME --runs 1000 --seed 0`."""
    r = mc(name, 1000)
    v, s = r.verdict, r.summary()
    lo, hi = v["ci95"]
    n = len(r.scenario.state_names)
    says(
        f"| {label} | {v['value']:.3f} ({lo:.3f} to {hi:.3f}) ({n}) | {s['mean_anis']:.3f} | "
        f"{words}"
    )
    assert v["verdict"] in words


def test_q2b_anees_along_the_loop() -> None:
    r = mc("q2b", 1000)
    a, s = r.arrays, r.summary()
    t = a["t"]
    first = float(np.nanmean(a["anees"][(t > 0) & (t <= 60)]))
    says(f"from about {first:.1f} in the first minute to {a['anees'][-1]:.1f} at the end")
    says(f"only {100 * s['fraction_steps_anees_inside_band']:.0f}% of the steps")
    says(f"while {100 * s['fraction_updates_anis_inside_band']:.0f}% of the updates")


@pytest.mark.parametrize(("label", "filt"), [("EKF", "ekf"), ("UKF", "ukf")])
def test_the_batched_rows_of_which_filter_is_consistent_on_q2b(label: str, filt: str) -> None:
    """`beliefsim mc q2b --filter F --runs 200 --seed 0` (the PF rows: `make bench`)."""
    r = mc("q2b", 200, f"filter.type={filt}")
    v, s = r.verdict, r.summary()
    lo, hi = v["ci95"]
    inside = 100 * s["fraction_steps_anees_inside_band"]
    says(f"| {label} | {v['value']:.2f} ({lo:.2f} to {hi:.2f}) | {inside:.0f}% | {v['verdict']} |")


def test_the_ukf_over_1000_runs() -> None:
    ukf, ekf = mc("q2b", 1000, "filter.type=ukf").verdict, mc("q2b", 1000).verdict
    lo, hi = ukf["ci95"]
    says(f"Over 1000 runs the UKF's NEES is {ukf['value']:.2f} ({lo:.2f} to {hi:.2f})")
    says(f"by half as much as the EKF ({ekf['value']:.2f})")


def test_mistuning_is_detected() -> None:
    """`beliefsim mc q1 --runs 2048 --set filter.process_noise_scale=S`."""
    over = mc("q1", 2048, "filter.process_noise_scale=0.1").verdict
    under = mc("q1", 2048, "filter.process_noise_scale=10").verdict
    assert over["verdict"] == "overconfident" and under["verdict"] == "pessimistic"
    says(f"Q scaled by 0.1 gives a time-averaged NEES of {over['value']:.1f} on q1")
    says(f"Q scaled by 10 gives {under['value']:.2f}")


def test_filters_side_by_side_table() -> None:
    """`beliefsim compare q2b --filters ekf,ukf,pf --seed 3 --set filter.particles=2000`."""
    scs = [scenario_for("q2b", ["filter.particles=2000"], 3, f) for f in ("ekf", "ukf", "pf")]
    for name, rec, _ in run_filters(scs):
        s = summarize(rec)
        says(
            f"| {name} | {s['rmse_position_m']:.3f} | {s['rmse_heading_rad']:.4f} | "
            f"{s['mean_nees']:.2f} | {s['mean_nis']:.2f} |"
        )


def test_plaza2_table_and_what_each_step_bought(tmp_path: Path) -> None:
    """README "A real robot": `beliefsim compare examples/plaza2/data --filters
    ekf,ukf,pf`, dead reckoning (every range rejected) and the ablation."""
    from test_data_runs import PLAZA, plaza_ablation

    data = str(PLAZA / "data")
    scs = [scenario_for(data, [], None, f) for f in ("ekf", "ukf", "pf")]
    for name, rec, _ in run_filters(scs):
        s = summarize(rec)
        says(f"| {name} | {s['rmse_position_m']:.4g} | {s['rmse_heading_rad']:.4g} | "
             f"{s['mean_nis']:.3f} |")  # fmt: skip
    dr = summarize(run(load(data, ["sensors[0].gate=1e-9"])))
    says(f"| dead reckoning | {dr['rmse_position_m']:.4g} | {dr['rmse_heading_rad']:.4g} | — |")
    steps, bias = plaza_ablation(tmp_path)
    says(f"unbiased with a 1 m noise, {steps[0]:.3f} m; the bias as a state, {steps[1]:.3f} m")
    says(f"(it settles near {bias:.1f} m: the ranges read long)")
    says(f"a 1.5 m range noise for their spread, {steps[2]:.3f} m; the gate at 0.999, "
         f"{steps[3]:.3f} m")  # fmt: skip
    says(f"the range scale as a state, {steps[4]:.3f} m")
    says(f"the odometry's heading-rate bias as a state, {steps[5]:.3f} m.")


def test_plaza_as_slam() -> None:
    """`beliefsim run examples/plazaN/data` with the beacons given and with
    `--set 'sensors[0].estimate_landmarks=true'`: issue 20's targets on Plaza2 (RMSE
    against the GPS at most 1.5 m, beacons at most 2.3 m RMS at the end), and the same
    import defaults on Plaza1."""
    for n in (2, 1):
        data = str(Path(__file__).resolve().parents[1] / "examples" / f"plaza{n}" / "data")
        known = summarize(run(load(data)))
        rec = run(load(data, ["sensors[0].estimate_landmarks=true"]))
        s = summarize(rec)
        assert rec.slam is not None and s["landmarks_estimated"] == 4
        assert s["rmse_position_m"] <= 1.5 and s["map_rmse_m"] <= 2.3
        t0 = rec.scenario.initial_t
        placed = ", ".join(f"{rec.t[c] - t0:.1f}" for c in rec.slam.created.tolist())
        says(f"| Plaza{n} | {known['rmse_position_m']:.3f} | {s['rmse_position_m']:.3f} | "
             f"{s['map_rmse_m']:.3f} | {placed} |")  # fmt: skip


def test_fastslam_on_plaza2() -> None:
    """`beliefsim run examples/plaza2/data --set 'sensors[0].estimate_landmarks=true'
    --filter pf --set filter.particles=2000` (and 1,000): the guide's FastSLAM sentence."""
    data = str(ROOT / "examples" / "plaza2" / "data")
    slam = ["sensors[0].estimate_landmarks=true", "filter.type=pf"]
    s = {n: summarize(run(load(data, [*slam, f"filter.particles={n}"]))) for n in (2000, 1000)}
    assert s[2000]["rmse_position_m"] <= 1.5 and s[2000]["map_rmse_m"] <= 2.3  # issue 20
    says(f"on Plaza2 (seed 0) it ends {s[2000]['rmse_position_m']:.3f} m from the GPS, its "
         f"beacons {s[2000]['map_rmse_m']:.3f} m RMS")  # fmt: skip
    says(f"too few: the same seed ends {s[1000]['rmse_position_m']:.3f} m off")


def test_ukf_slam() -> None:
    """`beliefsim run slam --seed 7 --set filter.type=ukf` (and ekf), and Plaza2 with the
    beacons unknown with either filter: the guide's UKF-SLAM sentence."""
    s = {f: summarize(run(load("slam", [f"filter.type={f}"], seed=7))) for f in ("ukf", "ekf")}
    data = str(ROOT / "examples" / "plaza2" / "data")
    p = {f: summarize(run(load(data, ["sensors[0].estimate_landmarks=true",
                                      f"filter.type={f}"]))) for f in ("ukf", "ekf")}  # fmt: skip
    assert p["ukf"]["rmse_position_m"] <= 1.5 and p["ukf"]["map_rmse_m"] <= 2.3  # issue 20
    says(f"(mean robot NEES {s['ukf']['mean_nees']:.1f} against {s['ekf']['mean_nees']:.1f})")
    says(f"it ends {p['ukf']['rmse_position_m']:.3f} m from the GPS and its beacons "
         f"{p['ukf']['map_rmse_m']:.3f} m RMS from the surveyed ones (EKF "
         f"{p['ekf']['rmse_position_m']:.3f} m and {p['ekf']['map_rmse_m']:.3f} m)")  # fmt: skip


def test_fastslam() -> None:
    """`beliefsim run slam --seed 7 --filter pf --set filter.particles=500`: the guide's
    FastSLAM sentence (its RMSE against EKF-SLAM's, its NEES)."""
    p = summarize(run(load("slam", ["filter.type=pf", "filter.particles=500"], seed=7)))
    e = summarize(run(load("slam", seed=7)))
    says(f"position RMSE {p['rmse_position_m']:.3f} m against the EKF's "
         f"{e['rmse_position_m']:.3f} m) and the least honest about it (mean robot NEES "
         f"{p['mean_nees']:.0f})")  # fmt: skip


def test_bearing_only_slam() -> None:
    """`beliefsim run slam --seed 0 --smooth` with a bearing sensor, and the preset as it
    is: the guide's bearing-only sentence (landmarks placed, RMSE filtered and smoothed)."""
    b = run(load("slam", [*BEARING, "filter.smooth=true"], seed=0))
    assert b.slam is not None
    s = summarize(b)
    rb = summarize(preset_run("slam", 0))
    says(f"places {int(b.slam.placed.sum())} of the 12 landmarks, and the robot ends with a "
         f"position RMSE of {s['rmse_position_m']:.3f} m, against {rb['rmse_position_m']:.3f} m "
         f"with range and bearing; the full-SLAM smoother brings it to "
         f"{s['smoother']['rmse_position_m']:.3f} m")  # fmt: skip


def test_tune_a_filter_sweep_of_q2b(tmp_path: Path) -> None:
    """README "Tune a filter": the 1-key sweep's table and cost, the 2-key claim."""
    import beliefsim as bs

    one = bs.sweep("q2b", ["filter.process_noise_scale=1,1.1,1.2,1.3,1.5"], runs=1000, seed=0,
                   out=tmp_path / "one")  # fmt: skip
    rows = one.rows
    for r in rows:
        says(f"| {r['filter.process_noise_scale']} | {r['anees']:.3f} ({r['anees_lo']:.3f}-"
             f"{r['anees_hi']:.3f}) | {r['verdict']} | {r['rmse_position_m']:.4f} |")  # fmt: skip
    first = next(r for r in rows if r["verdict"] == "consistent")
    cost = 100 * (first["rmse_position_m"] / rows[0]["rmse_position_m"] - 1)
    says(f"The smallest consistent scale costs {cost:.1f}% (scale "
         f"{first['filter.process_noise_scale']}: {first['rmse_position_m']:.4f} m against "
         f"{rows[0]['rmse_position_m']:.4f} m)")  # fmt: skip
    two = bs.sweep("q2b", ["filter.process_noise_scale=1,1.5,2",
                           "filter.measurement_noise_scale=0.5,1,2"], runs=500, seed=0,
                   out=tmp_path / "two")  # fmt: skip
    by_r = {}
    for r in two.rows:
        by_r.setdefault(r["filter.measurement_noise_scale"], set()).add(r["verdict"])
    assert by_r[0.5] == {"overconfident"} and by_r[2] == {"pessimistic"}
    says("shrinking R makes the EKF overconfident whatever Q, growing it makes the filter "
         "pessimistic")  # fmt: skip


def test_the_from_python_block_runs_as_written(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The README's "From Python" block, executed as a user pastes it (in an empty folder:
    it writes out/...). It once failed as written: its report mixed a seed-7 record with
    a comparison over seed 3 (two truths)."""
    text = (ROOT / "docs" / "guide" / "python.md").read_text(encoding="utf-8")
    section = text.split("# From Python\n", 1)[1]
    block = section.split("```python\n", 1)[1].split("\n```", 1)[0]
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {}
    exec(compile(block, "docs/guide/python.md (From Python)", "exec"), namespace)
    assert (tmp_path / "out" / "q2b.html").is_file()
    assert (tmp_path / "out" / "q2b" / "steps.csv").is_file()
    assert (tmp_path / "out" / "sweep" / "sweep.csv").is_file()


def test_the_readmes_scenario_file_is_the_q2b_preset_and_every_toml_block_parses() -> None:
    """The README's annotated scenario file is q2b as shipped (a preset changed without
    its README, or a comment that lists too few filters next to a wrong value, fails);
    every other TOML block is valid TOML."""
    import dataclasses
    import re
    import tomllib

    from beliefsim.scenarios import from_dict

    text = "\n".join(p.read_text(encoding="utf-8") for p in doc_pages())
    first = (ROOT / "docs" / "guide" / "scenario-files.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```toml\n(.*?)\n```", first, re.S)[:1]
    blocks += re.findall(r"```toml\n(.*?)\n```", text, re.S)
    assert len(blocks) >= 5
    doc = from_dict(tomllib.loads(blocks[0]))
    assert dataclasses.replace(doc, source="") == dataclasses.replace(load("q2b"), source="")
    for b in blocks[1:]:
        tomllib.loads(b)


def test_slam_finding() -> None:
    """`beliefsim run slam --seed 7` with and without first-estimates Jacobians, and the
    end-of-run NEES of seeds 0..11: EKF-SLAM's overconfidence, measured."""
    from scipy.stats import chi2

    fej = 'filter.jacobians="first_estimates"'
    rows = []
    for over in ([], [fej]):
        s = summarize(run(load("slam", over, seed=7)))
        rows.append(
            f"| {s['rmse_position_m']:.3f} | {s['map_rmse_m']:.3f} | {s['mean_nees']:.2f} | "
            f"{s['mean_nees_map']:.1f} |"
        )
    says(f"| standard EKF-SLAM {rows[0]} | first-estimates Jacobians {rows[1]}")
    ends = {}
    for name, over in (("std", []), ("fej", [fej])):
        base = load("slam", over)
        recs = [run(base.with_seed(s)) for s in range(12)]
        robot = sum(float(r.nees[-1]) for r in recs)
        whole = sum(float(r.slam.nees_map[-1]) for r in recs)  # type: ignore[union-attr]
        dof = sum(3 + 2 * int(r.slam.placed.sum()) for r in recs)  # type: ignore[union-attr]
        ends[name] = (robot, whole, dof)
    (r_s, w_s, dof), (r_f, w_f, _) = ends["std"], ends["fej"]
    hi3, hi = chi2.ppf(0.999, 36), chi2.ppf(0.999, dof)
    assert r_s > hi3 > r_f  # the standard EKF overconfident, the first-estimates one not
    says(
        f"the standard EKF's robot NEES at the end sums to {r_s:.1f} against a chi-square(36) "
        f"99.9% bound of {hi3:.1f}"
    )
    says(f"With first-estimates Jacobians it sums to {r_f:.1f}.")
    says(f"The whole state's ({dof} dof over the twelve runs) sums to {w_s:.1f} and {w_f:.1f} "
         f"against a bound of {hi:.1f}")  # fmt: skip


def test_slam_batches() -> None:
    """`beliefsim mc slam --runs 200` with and without first-estimates Jacobians."""
    words = []
    for over in ([], ['filter.jacobians="first_estimates"']):
        m = mc("slam", 200, *over)
        v, w = m.verdict, m.map_summary()["verdict"]
        words.append((v, w))
    (std, std_map), (fej, fej_map) = words
    assert std["verdict"] == "overconfident" and fej["verdict"] == "consistent"
    assert std_map["verdict"] == fej_map["verdict"] == "overconfident"
    says(
        f"the robot is overconfident with the standard EKF ({std['value']:.3f}, 95% interval "
        f"{std['ci95'][0]:.3f} to {std['ci95'][1]:.3f}, against 3) and consistent with first "
        f"estimates ({fej['value']:.3f}, {fej['ci95'][0]:.3f} to {fej['ci95'][1]:.3f})"
    )
    says(f"(NEES per dof {std_map['value']:.3f} and {fej_map['value']:.3f}, against 1)")


def test_unknown_association() -> None:
    """`beliefsim run slam-clutter --seed 7` and `beliefsim mc slam-clutter --runs 20`."""
    s = summarize(run(load("slam-clutter", seed=7)))
    a = s["association"]
    real = a["measurements"] - a["clutter"]
    says(
        f"Seed 7: {a['correct']} of the {real} measurements of landmarks paired right, "
        f"{a['wrong']} wrong, {a['missed']} missed; {a['clutter_rejected']} of {a['clutter']} "
        f"false reports rejected, {a['new_from_clutter']} landmarks from them, "
        f"{a['duplicates']} duplicates; {s['landmarks_estimated']} landmarks mapped, map RMSE "
        f"{s['map_rmse_m']:.3f} m, position RMSE {s['rmse_position_m']:.3f} m."
    )
    m = mc("slam-clutter", 20)
    b = m.map_summary()["association"]
    worst = int(np.argmax(m.arrays["run_association_duplicates"]))
    assert b["duplicates"] == int(m.arrays["run_association_duplicates"][worst])  # one run's
    says(
        f"Over 20 runs: {100 * b['fraction_correct']:.2f}% of the measurements of landmarks "
        f"paired right, {b['duplicates']} duplicates, {b['new_from_clutter']} landmark from "
        f"clutter; all {b['duplicates']} duplicates are one run's, whose loop closes on the "
        f"wrong landmarks (its robot NEES averages {m.arrays['run_mean_nees'][worst]:.0f})."
    )

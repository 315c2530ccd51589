"""The report of a Monte Carlo record: its scenario, statistics, verdict and figures."""

from __future__ import annotations

from pathlib import Path

from beliefsim.metrics import chi2_band
from beliefsim.reporting.document import Section, Table
from beliefsim.reporting.runs import scenario_table


def build_mc(p: Path) -> tuple[str, list[Section]]:
    from beliefsim.record.mc import load_mc
    from beliefsim.scenarios import load
    from beliefsim.viz.mc_figures import mc_figures

    summary, arrays = load_mc(p)
    scenario = load(str(p / "scenario.toml"))
    v = summary["verdict"]
    title = (
        f"beliefsim Monte Carlo report: {summary['scenario']}, {summary['runs']} runs "
        f"from seed {summary['seed']}"
    )
    t = Table("mc", "Monte Carlo summary (from summary.json)", ["quantity", "value"])
    for name, key in (
        ("runs", "runs"),
        ("seed", "seed"),
        ("filter", "filter"),
        ("steps", "steps"),
        ("updates per run", "updates"),
        ("mean ANEES over steps", "mean_anees"),
        ("NEES dof n", "nees_dof"),
        ("mean ANIS over updates", "mean_anis"),
        ("NIS dof m", "nis_dof"),
        ("RMSE position (m)", "rmse_position_m"),
        ("RMSE heading (rad)", "rmse_heading_rad"),
        ("fraction of steps with ANEES inside its band", "fraction_steps_anees_inside_band"),
        ("fraction of updates with ANIS inside its band", "fraction_updates_anis_inside_band"),
        ("skipped updates", "skipped_updates"),
    ):
        t.rows.append([name, summary.get(key)])
    vt = Table(
        "verdict",
        "Verdict",
        ["statistic", "value", "expected", "95% lower", "95% upper", "runs", "verdict"],
    )
    if "value" in v:
        vt.rows.append(
            [
                v["statistic"],
                v["value"],
                v["expected"],
                v["ci95"][0],
                v["ci95"][1],
                v["runs"],
                v["verdict"],
            ]
        )
    nis_lo, nis_hi = (
        chi2_band(int(summary["nis_dof"]), int(arrays["anis_runs"].sum()))
        if summary.get("nis_dof")
        else (None, None)
    )
    if summary.get("mean_anis") is not None:
        vt.rows.append(
            [
                "NIS over all runs and updates",
                summary["mean_anis"],
                summary["nis_dof"],
                nis_lo,
                nis_hi,
                summary["runs"],
                "—",
            ]
        )
    said = [v.get("words", v["verdict"])]
    m = summary.get("map")
    if m is not None and "value" in m["verdict"]:  # SLAM: robot and map together
        mv = m["verdict"]
        vt.rows.append([mv["statistic"], mv["value"], mv["expected"], mv["ci95"][0],
                        mv["ci95"][1], mv["runs"], mv["verdict"]])  # fmt: skip
        said.append(f"Robot and map together: {mv.get('words', mv['verdict'])}.")
        if m.get("rmse_m_end") is not None:
            said.append(f"The map's RMSE at the end: {m['rmse_m_end']:.3g} m.")
    sections = [
        Section("Scenario", tables=[scenario_table([(scenario.filter.type, scenario)])]),
        Section("Summary", tables=[t]),
        Section("Verdict", text=said, tables=[vt]),
        Section("Figures", figures=list(mc_figures(scenario, arrays, v).items())),
    ]
    return title, sections


# --------------------------------------------------------------------------- output

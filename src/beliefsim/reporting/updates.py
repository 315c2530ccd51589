"""The report's sections on every update of a run: the effect of each (prior and
posterior, NIS, the gain's pull), per sensor and landmark, and its figure."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from beliefsim.record.model import RunRecord
from beliefsim.reporting.document import Cell, Section, Table

if TYPE_CHECKING:
    from beliefsim.analysis.updates import UpdateEffect


def _per_landmark_table(i: int, effects: list[UpdateEffect]) -> Table:
    """What a measurement does, per sensor and landmark: how many updates, the mean NIS
    and the mean reductions of trace(P) and of the position ellipse."""
    t = Table(
        f"update-landmarks-{i}",
        "Per sensor and landmark",
        ["sensor", "landmark", "updates", "mean NIS", "trace −% (mean)", "area −% (mean)",
         "moved (m, mean)"],
    )  # fmt: skip
    groups: dict[tuple[int, int], list[UpdateEffect]] = {}
    for u in effects:
        groups.setdefault((u.sensor, u.landmark), []).append(u)
    for (j, lm), us in sorted(groups.items()):
        t.rows.append(
            [
                j,
                None if lm < 0 else lm,
                len(us),
                float(np.mean([u.nis for u in us])),
                float(np.mean([u.trace_reduction_pct for u in us])),
                float(np.mean([u.area_reduction_pct for u in us])),
                float(np.mean([u.moved_m for u in us])),
            ]
        )
    return t


def updates_sections(i: int, label: str, rec: RunRecord) -> Section:
    from beliefsim.analysis.updates import effect_statistics, update_effects

    effects = update_effects(rec)
    mnames = rec.measurement_names
    sec = Section(f"What happens when a measurement arrives — {label}")
    if not effects:  # dead reckoning, or nothing in view: no table or figure to show
        sec.text.append("No measurement updated this run: the estimate is the prediction alone.")
        return sec
    st = effect_statistics(effects)
    if effects:
        tr = st["trace reduction (%)"]
        ar = st["area reduction (%)"]
        tw = st.get("fraction of the way to the measurement", {"mean": math.nan})
        sec.text.append(
            f"Over {len(effects)} updates, trace(P) falls by {tr['mean']:.1f}% on average "
            f"(from {st['trace before']['mean']:.4g} to {st['trace after']['mean']:.4g}), "
            f"and the 95% position ellipse's area by {ar['mean']:.1f}% "
            f"(min {ar['min']:.1f}%, max {ar['max']:.1f}%): every update shrinks the "
            "uncertainty (P+ ≤ P- in the Loewner order, a test checks it). "
            f"The position estimate moves on average {st['mean moved (m)']['mean']:.3g} m, "
            f"{100 * tw['mean']:.0f}% of the way toward the position the measurement implies; "
            f"the mean NIS is {st['NIS']['mean']:.3f}."
        )
    stats_t = Table(
        f"update-stats-{i}",
        "Statistics over all updates",
        ["quantity", "mean", "median", "min", "max"],
    )
    for name, d in st.items():
        stats_t.rows.append([name, d["mean"], d["median"], d["min"], d["max"]])
    sec.tables.append(stats_t)
    header = (
        ["k", "t (s)"]
        + [f"z_{n}" for n in mnames]
        + [f"ν_{n}" for n in mnames]
        + [
            "NIS",
            "gain K",
            "trace before",
            "trace after",
            "trace −%",
            "area before (m²)",
            "area after (m²)",
            "area −%",
            "moved (m)",
            "toward z",
        ]
    )
    sc = rec.scenario
    # a SLAM update's gain spans the map, which the record does not keep (nor can a model
    # read back without its code give one): the column goes, and the table says why
    gains = any(math.isfinite(g) for u in effects for row in u.gain for g in row)
    if not gains:
        header.remove("gain K")
    if sc.labelled:
        header[2:2] = ["sensor", "landmark"]
        sec.tables.append(_per_landmark_table(i, effects))
    t = Table(f"updates-{i}", "Every update" if gains else "Every update (the gain K "
              "spans the map in SLAM and is not recorded)", header)  # fmt: skip
    for u in effects:
        zs: list[Cell] = [None] * len(mnames)
        nus: list[Cell] = [None] * len(mnames)
        for c, zv, nv in zip(sc.measurement_columns(u.sensor), u.z, u.innovation, strict=True):
            zs[c] = zv
            nus[c] = nv
        gain = "[" + "; ".join(" ".join(f"{g:.3g}" for g in row) for row in u.gain) + "]"
        ids: list[Cell] = [u.sensor, None if u.landmark < 0 else u.landmark]
        t.rows.append(
            [
                u.k,
                u.t,
                *(ids if sc.labelled else []),
                *zs,
                *nus,
                u.nis,
                *([gain] if gains else []),
                u.trace_before,
                u.trace_after,
                u.trace_reduction_pct,
                u.area_before,
                u.area_after,
                u.area_reduction_pct,
                u.moved_m,
                u.toward_measurement,
            ]
        )
    sec.tables.append(t)
    sec.figures.append((f"updates-{i}.png", _update_figure(label, effects)))
    return sec


def _update_figure(label: str, effects: list[Any]) -> bytes:
    from beliefsim.viz._mpl import MEASURE, PRIOR, figure_bytes, legend_outside, new_figure

    fig = new_figure(9, 4.2)
    ax1, ax2 = fig.subplots(1, 2)
    t = [u.t for u in effects]
    ax1.plot(
        t, [u.area_before for u in effects], "v-", ms=3, lw=0.8, color=PRIOR, label="before update"
    )
    ax1.plot(
        t,
        [u.area_after for u in effects],
        "^-",
        ms=3,
        lw=0.8,
        color="#1f77b4",
        label="after update",
    )
    ax1.set(
        xlabel="time t (s)", ylabel="95% ellipse area (m²)", title=f"{label}: area at each update"
    )
    legend_outside(ax1, "below", 2)
    ax1.grid(alpha=0.3)
    ax2.hist([u.area_reduction_pct for u in effects], bins=20, color=MEASURE, alpha=0.7)
    ax2.set(xlabel="area reduction (%)", ylabel="updates", title="reduction per update")
    ax2.grid(alpha=0.3)
    return figure_bytes(fig)

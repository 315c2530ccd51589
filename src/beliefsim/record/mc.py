"""The Monte Carlo record: scenario.toml, summary.json, results.npz (and figures).

``results.npz`` arrays (K steps, U updates, N runs; docs/reference/run-record.md):
seeds (N,) uint64, t (K+1,), anees / anees_lo / anees_hi / anees_runs (K+1,),
rmse_position / rmse_heading (K+1,), update_k / update_sensor / nis_dof (U,),
anis / anis_lo / anis_hi / anis_runs (U,), run_mean_nees / run_mean_nis /
run_rmse_position / run_rmse_heading / run_skipped (N,), and with --keep-runs
kept_nees (N, K+1) and kept_nis (N, U).
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from beliefsim._version import __version__
from beliefsim.errors import RecordError
from beliefsim.metrics import finite_or_none, fraction_inside
from beliefsim.record.npz import npz_bytes
from beliefsim.record.outputs import MONTE_CARLO, write_dir
from beliefsim.scenarios import dumps
from beliefsim.scenarios.values import Scenario

Array = NDArray[np.float64]

MC_FILES = ("scenario.toml", "summary.json", "results.npz")  # and the figures (record/outputs)


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """The statistics of N runs of one scenario; ``arrays`` are what results.npz holds."""

    scenario: Scenario
    seed: int
    runs: int
    arrays: dict[str, Array]
    verdict: dict[str, Any]
    engine: str = "numpy"
    #: a SLAM batch's verdict on robot and map together (analysis.montecarlo), or None
    map_verdict: dict[str, Any] | None = None

    def summary(self) -> dict[str, Any]:
        """The summary.json document."""
        a = self.arrays
        sc = self.scenario
        nees_inside = fraction_inside(a["anees"], a["anees_lo"], a["anees_hi"])
        nis_inside = fraction_inside(a["anis"], a["anis_lo"], a["anis_hi"])
        return {
            "kind": "monte_carlo",
            "scenario": sc.name,
            "seed": self.seed,
            "runs": self.runs,
            "filter": sc.filter.type,
            "engine": self.engine,
            "steps": sc.steps,
            "updates": len(a["update_k"]),
            "nees_dof": len(sc.state_names),
            "nis_dof": int(a["nis_dof"][0]) if len(a["nis_dof"]) else None,
            "mean_anees": finite_or_none(np.nanmean(a["anees"][1:])),
            "mean_anis": finite_or_none(np.nanmean(a["anis"])) if len(a["anis"]) else None,
            "rmse_position_m": finite_or_none(np.sqrt(np.mean(a["rmse_position"][1:] ** 2))),
            "rmse_heading_rad": finite_or_none(np.sqrt(np.mean(a["rmse_heading"][1:] ** 2)))
            if sc.pose
            else None,
            "fraction_steps_anees_inside_band": nees_inside,
            "fraction_updates_anis_inside_band": nis_inside,
            "skipped_updates": int(a["run_skipped"].sum()),
            "verdict": self.verdict,
            **({"map": self.map_summary()} if "anees_map" in a else {}),
            "arrays": sorted(a),
            "version": __version__,
        }

    def map_summary(self) -> dict[str, Any]:
        """A SLAM batch's map: the whole state's ANEES (robot and placed landmarks) over
        time against its band, its verdict (the per-run time-averaged NEES per dof
        against 1), and the map's RMSE at the end."""
        a = self.arrays
        return {
            "mean_anees": finite_or_none(np.nanmean(a["anees_map"][1:])),
            "mean_dof": finite_or_none(np.nanmean(a["anees_map_dof"][1:])),
            "fraction_steps_anees_inside_band": fraction_inside(
                a["anees_map"], a["anees_map_lo"], a["anees_map_hi"]
            ),
            "rmse_m_end": finite_or_none(a["map_rmse"][-1]),
            "verdict": self.map_verdict or {"verdict": "undetermined"},
            **({"association": self.association()} if "run_association_correct" in a else {}),
        }

    def association(self) -> dict[str, Any]:
        """An unknown association's counts (one run's summary.json ``association``) summed
        over the runs, with the share of the true landmarks' measurements paired right and
        the landmarks duplicated per run."""
        a = self.arrays
        pre = "run_association_"
        out: dict[str, Any] = {
            k[len(pre) :]: int(a[k].sum()) for k in sorted(a) if k.startswith(pre)
        }
        real = out["measurements"] - out["clutter"]
        out["fraction_correct"] = out["correct"] / real if real else None
        out["duplicates_per_run"] = out["duplicates"] / len(a[pre + "correct"])
        out["new_from_clutter_per_run"] = out["new_from_clutter"] / len(a[pre + "correct"])
        return out


#: Per-run arrays --keep-runs adds beyond the statistics (the engine's trace is for tests).
KEEP = ("kept_nees", "kept_nis")


def write_mc(
    result: MonteCarloResult, out: Path | str, figures: Mapping[str, bytes] | None = None
) -> Path:
    """Write the record of a Monte Carlo batch to ``out`` atomically, with ``figures``
    (name -> PNG bytes: what viz.mc_figures draws; a record never draws them itself)."""
    arrays = {k: v for k, v in result.arrays.items() if not k.startswith("kept_") or k in KEEP}
    files: dict[str, str | bytes] = {
        "scenario.toml": dumps(result.scenario),
        **result.scenario.carried_code(),
        "summary.json": json.dumps(_plain(result.summary()), indent=2) + "\n",
        "results.npz": npz_bytes(arrays),
    }
    files.update(figures or {})
    return write_dir(Path(out), files, MONTE_CARLO)


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def load_mc(path: Path | str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """summary.json and the arrays of results.npz of a Monte Carlo record."""
    path = Path(path)
    for name in MC_FILES:
        if not (path / name).is_file():
            raise RecordError(f"{path}: not a Monte Carlo record: missing {name}")
    try:
        summary = json.loads((path / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise RecordError(f"{path}/summary.json: unreadable: {e}") from None
    try:
        with np.load(path / "results.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise RecordError(f"{path}/results.npz: unreadable: {e}") from None
    return summary, arrays

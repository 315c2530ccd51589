"""beliefsim: simulate 2D mobile robots and estimate their state with Bayesian filters.

The Python API (``beliefsim.api``; docs/guide/python.md):

    import beliefsim as bs

    rec = bs.run(bs.load_scenario("q2b"), seed=7)
    rec.summary["rmse_position_m"], rec.plot("consistency")
    bs.monte_carlo("q2b", runs=1000).summary["verdict"]

The flow of data is one way (docs/ARCHITECTURE.md):

    scenario -> simulate (truth + measurements) -> estimate (a filter) -> RunRecord
             -> write/read (steps.csv, summary.json, scenario.toml) -> analysis, views

Names are imported on first use, so ``import beliefsim`` stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from beliefsim._version import __version__

if TYPE_CHECKING:
    from beliefsim.api import (
        Animation,
        Comparison,
        EngineName,
        FilterType,
        MonteCarlo,
        RunRecord,
        Scenario,
        build_scenario,
        compare,
        load_record,
        load_scenario,
        monte_carlo,
        presets,
        report,
        run,
        sweep,
    )

__all__ = [
    "Animation",
    "Comparison",
    "EngineName",
    "FilterType",
    "MonteCarlo",
    "RunRecord",
    "Scenario",
    "__version__",
    "build_scenario",
    "compare",
    "load_record",
    "load_scenario",
    "monte_carlo",
    "presets",
    "report",
    "run",
    "sweep",
]


def __getattr__(name: str) -> Any:
    if name in __all__ and name != "__version__":
        from beliefsim import api

        return getattr(api, name)
    raise AttributeError(f"module 'beliefsim' has no attribute {name!r}")

"""beliefsim: simulate 2D mobile robots and estimate their state with Bayesian filters.

The flow of data is one way (README "Layout", docs/decisions/):

    scenario -> simulate (truth + measurements) -> estimate (a filter) -> RunRecord
             -> write/read (steps.csv, summary.json, scenario.toml) -> analysis
"""

from beliefsim._version import __version__

__all__ = ["__version__"]

"""The literal types of the API's names (``beliefsim.FilterType``, ``EngineName``)."""

from __future__ import annotations

from typing import Literal

FilterType = Literal["kf", "ekf", "ukf", "pf"]
"""The filters a scenario can name (``filter.type``; ``beliefsim presets`` lists them)."""

EngineName = Literal["auto", "numba", "numpy"]
"""The Monte Carlo engines (``--engine``): auto (by batch size and compile cache), numba
(compiled, the ``fast`` extra), numpy."""

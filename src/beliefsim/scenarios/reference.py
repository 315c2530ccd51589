"""Every key of a scenario file, with its meaning and default (``beliefsim keys``),
assembled from the declarations the parsers check tables against: the top level, each
motion and sensor kind (scenarios/kinds), [initial], [control], [filter] with each
filter's own options (filters/registry.py), and [data]."""

from __future__ import annotations

from beliefsim.filters import registry
from beliefsim.scenarios.data import DATA_KEYS
from beliefsim.scenarios.keys import Key, listing
from beliefsim.scenarios.kinds import MOTION_KINDS, SENSOR_KINDS
from beliefsim.scenarios.schema import CONTROL_KEYS, INITIAL_KEYS, TOP_KEYS
from beliefsim.scenarios.schema import DATA_KEYS as DATA_TOP_KEYS
from beliefsim.scenarios.tables import FILTER_KEYS

#: the tables ``beliefsim keys TABLE`` can show
TABLES = ("top", "motion", "sensors", "initial", "control", "filter", "data")


def _options(name: str) -> tuple[Key, ...]:
    return tuple(Key(k, o.help, o.default) for k, o in registry.options(name).items())


def sections(table: str | None = None) -> list[list[str]]:
    """The listing, one block of lines per table (or per kind of a table)."""
    out: list[list[str]] = []
    if table in (None, "top"):
        out.append(listing("top level (a simulated run)", TOP_KEYS))
        out.append(listing("top level (a data run: with [data], without steps)", DATA_TOP_KEYS))
    if table in (None, "motion"):
        for name, mkind in MOTION_KINDS.items():
            out.append(listing(f'[motion] type = "{name}"', mkind.keys))
    if table in (None, "sensors"):
        for name, skind in SENSOR_KINDS.items():
            out.append(listing(f'[[sensors]] type = "{name}"', skind.keys))
    if table in (None, "initial"):
        out.append(listing("[initial]", INITIAL_KEYS))
    if table in (None, "control"):
        out.append(listing("[control]", CONTROL_KEYS))
    if table in (None, "filter"):
        out.append(listing("[filter]", FILTER_KEYS))
        for name in registry.names():
            if registry.options(name):
                out.append(listing(f'[filter] type = "{name}": its options', _options(name)))
    if table in (None, "data"):
        out.append(listing("[data] (file names relative to the scenario file)", DATA_KEYS))
    return out

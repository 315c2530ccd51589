"""What a landmark sensor does not say and what it gets wrong (SPEC, "Build the map"):
which landmark a measurement is of (``association`` and its gates, the rule for new
landmarks), and the simulated sensor's imperfections (``detection``, ``clutter``,
``field_of_view``). Each key is checked here and its field named in the error."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from beliefsim.errors import ScenarioError
from beliefsim.scenarios.checks import choice, fail, number, positive_int, vector
from beliefsim.scenarios.keys import Key

#: ``association``: known (the simulator's or the data's labels), gated nearest
#: neighbour, joint compatibility branch and bound (filters/association.py)
ASSOCIATIONS = ("known", "nearest", "jcbb")

#: the keys of this module, each with its meaning and default (SensorSpec's fields of
#: the same names)
SENSING = (
    Key("association", "which landmark a measurement is of: known, nearest or jcbb", "known"),
    Key("association_gate", "pair a measurement within this chi-square probability", 0.99),
    Key("new_landmark_gate", "SLAM: beyond this one, a measurement starts a tentative "
        "landmark", 0.9999),
    Key("confirm_sightings", "SLAM: a tentative landmark is placed after this many "
        "sightings...", 3),
    Key("confirm_within", "... within this many reports", 5),
    Key("detection", "simulated: the probability a landmark in view is reported", 1.0),
    Key("clutter", "simulated: the mean number of false reports per report (Poisson)", 0.0),
    Key("field_of_view", "simulated: the bearings seen [lo, hi] (rad)", None, "all around"),
)  # fmt: skip
KEYS: dict[str, Any] = {k.name: k.default for k in SENSING}


def _probability(value: Any, path: str) -> float:
    p = number(value, path)
    if not 0.0 < p < 1.0:
        raise fail(path, "a probability between 0 and 1 (such as 0.99)", value)
    return p


def sensing_keys(
    t: Mapping[str, Any], path: str, kind: str, data_run: bool, slam: bool
) -> dict[str, Any]:
    """The association and imperfection keys of landmark sensor ``path`` (a table ``t``
    of type ``kind``), checked together; only those given are returned."""
    out: dict[str, Any] = {}
    assoc = choice(t.get("association", "known"), f"{path}.association", ASSOCIATIONS)
    unknown = assoc != "known"
    if unknown and kind != "range_bearing":
        raise ScenarioError(
            f"{path}.association",
            f"expected known for a {kind} sensor (one {kind} reading cannot tell landmarks "
            f"apart: nearest and jcbb need range_bearing), got {assoc!r}",
        )
    if assoc != "known":
        out["association"] = assoc
    tuning = ("association_gate", "new_landmark_gate", "confirm_sightings", "confirm_within")
    for key in tuning:
        if key in t and not unknown:
            raise ScenarioError(
                f"{path}.{key}", 'expected association = "nearest" or "jcbb" beside it'
            )
    if not slam:
        for key in tuning[1:]:
            if key in t:
                raise ScenarioError(
                    f"{path}.{key}",
                    "expected estimate_landmarks = true beside it (a known map has no new "
                    "landmarks)",
                )
    if "association_gate" in t:
        out["association_gate"] = _probability(t["association_gate"], f"{path}.association_gate")
    if "new_landmark_gate" in t:
        out["new_landmark_gate"] = _probability(t["new_landmark_gate"], f"{path}.new_landmark_gate")
    gate = out.get("association_gate", KEYS["association_gate"])
    if out.get("new_landmark_gate", KEYS["new_landmark_gate"]) < gate:
        raise ScenarioError(
            f"{path}.new_landmark_gate",
            f"expected at least association_gate ({gate:g}): a measurement must fit no "
            f"landmark worse than the association gate before it starts a new one, got "
            f"{out['new_landmark_gate']:g}",
        )
    for key in ("confirm_sightings", "confirm_within"):
        if key in t:
            out[key] = positive_int(t[key], f"{path}.{key}")
    if out.get("confirm_within", KEYS["confirm_within"]) < out.get(
        "confirm_sightings", KEYS["confirm_sightings"]
    ):
        raise ScenarioError(
            f"{path}.confirm_within",
            "expected at least confirm_sightings (reports in which a tentative landmark must "
            f"be seen that many times), got {out.get('confirm_within', KEYS['confirm_within'])}",
        )
    out |= _imperfections(t, path, kind, data_run, unknown)
    return out


def _imperfections(
    t: Mapping[str, Any], path: str, kind: str, data_run: bool, unknown: bool
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    given = [key for key in ("detection", "clutter", "field_of_view") if key in t]
    if given and data_run:
        raise ScenarioError(
            f"{path}.{given[0]}",
            "expected no simulated imperfection in a data run (the data's measurements "
            "are what the sensor reported)",
        )
    if "detection" in t:
        p = number(t["detection"], f"{path}.detection")
        if not 0.0 < p <= 1.0:
            raise fail(f"{path}.detection", "a probability in (0, 1]", t["detection"])
        out["detection"] = p
    if "clutter" in t:
        lam = number(t["clutter"], f"{path}.clutter")
        if not 0.0 <= lam <= 1000.0:
            raise fail(f"{path}.clutter", "a mean number of false reports in [0, 1000]", lam)
        if lam > 0 and not unknown:
            raise ScenarioError(
                f"{path}.clutter",
                'expected association = "nearest" or "jcbb" beside it (a false report has '
                "no landmark to be labelled with)",
            )
        if lam > 0 and kind != "bearing" and "max_range" not in t:
            raise ScenarioError(
                f"{path}.clutter",
                "expected max_range beside it (false ranges are drawn in [0, max_range])",
            )
        out["clutter"] = lam
    if "field_of_view" in t:
        lo, hi = vector(t["field_of_view"], f"{path}.field_of_view", 2)
        if not -math.pi <= lo < hi <= math.pi:
            raise fail(
                f"{path}.field_of_view",
                "[lo, hi] bearings (rad) with -pi <= lo < hi <= pi",
                t["field_of_view"],
            )
        out["field_of_view"] = (lo, hi)
    return out


def sensing_table(s: Any) -> dict[str, Any]:
    """The keys of SensorSpec ``s`` that differ from their defaults (scenario.toml)."""
    out: dict[str, Any] = {}
    for key, default in KEYS.items():
        value = getattr(s, key)
        if value != default:
            out[key] = list(value) if isinstance(value, tuple) else value
    return out

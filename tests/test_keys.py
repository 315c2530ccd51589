"""`beliefsim keys` lists every key of a scenario file with its default and meaning, from
the declarations the parsers check tables against (scenarios/keys.py): so the listing
names exactly the keys a table may hold, and its defaults are what a table that omits
them gets."""

from __future__ import annotations

import math

import pytest

from beliefsim.errors import ScenarioError
from beliefsim.scenarios import from_dict, read_preset
from beliefsim.scenarios.keys import REQUIRED
from beliefsim.scenarios.kinds import MOTION_KINDS, SENSOR_KINDS


def test_the_listing_names_every_kind_and_every_filter(cli) -> None:  # type: ignore[no-untyped-def]
    res = cli("keys")
    assert res.code == 0, res.err
    for name in MOTION_KINDS:
        assert f'[motion] type = "{name}"' in res.out
    for name in SENSOR_KINDS:
        assert f'[[sensors]] type = "{name}"' in res.out
    for title in ("top level (a simulated run)", "[initial]", "[control]", "[filter]",
                  '[filter] type = "pf": its options', "[data]"):  # fmt: skip
        assert title in res.out, title
    assert "  particles" in res.out and "= 1000" in res.out
    only = cli("keys", "sensors").out
    assert '[[sensors]] type = "compass"' in only and "[motion]" not in only


def _sensor(kind: str) -> dict:  # type: ignore[type-arg]
    noise = [[0.1, 0.0], [0.0, 0.01]] if kind == "range_bearing" else [[0.1]]
    return {"type": kind, "every": 8, "noise_cov": noise, "landmarks": [[10.0, 10.0]]}


@pytest.mark.parametrize("kind", ["range_bearing", "range", "bearing", "compass", "linear"])
def test_a_sensor_table_may_hold_exactly_the_listed_keys(kind: str) -> None:
    raw = read_preset("q2b")
    s = _sensor(kind)
    if kind == "compass":
        s = {k: v for k, v in s.items() if k != "landmarks"} | {"noise_cov": [[0.01]]}
    if kind == "linear":
        s = {"type": "linear", "every": 8, "C": [[1.0, 0, 0]], "noise_cov": [[0.1]]}
    raw["sensors"] = [s | {"no_such_key": 1}]
    raw["filter"] = {"type": "ekf"}
    with pytest.raises(ScenarioError) as info:
        from_dict(raw)
    allowed = str(info.value).split("(allowed: ", 1)[1].rstrip(")").split(", ")
    assert sorted(allowed) == sorted(k.name for k in SENSOR_KINDS[kind].keys)


@pytest.mark.parametrize("kind", ["range_bearing", "range"])
def test_each_listed_default_is_what_an_omitted_key_gives(kind: str) -> None:
    raw = read_preset("q2b")
    raw["sensors"] = [_sensor(kind)]
    raw["filter"] = {"type": "ekf"}
    spec = from_dict(raw).sensors[0]
    checked = 0
    for key in SENSOR_KINDS[kind].keys:
        if key.default is REQUIRED or not hasattr(spec, key.name) or key.shown:
            continue
        got = getattr(spec, key.name)
        if key.default is None:
            assert got is None, key.name
        elif isinstance(key.default, float):
            assert math.isclose(got, key.default), key.name
        else:
            assert got == key.default, key.name
        checked += 1
    assert checked >= 8


def test_the_motion_and_filter_defaults_are_what_omitted_keys_give() -> None:
    from beliefsim.scenarios.tables import FILTER_KEYS

    sc = from_dict(read_preset("q2b") | {"filter": {"type": "ekf"}})
    for key in FILTER_KEYS:
        if key.name in ("process_noise_scale", "measurement_noise_scale", "smooth", "jacobians"):
            assert getattr(sc.filter, key.name) == key.default, key.name
    raw = read_preset("q2b")
    raw["motion"] = {"type": "odometry"}
    raw["control"] = {"distance": 0.1, "turn": 0.0}
    m = from_dict(raw).motion
    for key in MOTION_KINDS["odometry"].keys:
        if key.name in ("distance_noise", "turn_noise", "turn_per_metre", "floor", "noise_cov"):
            assert getattr(m, key.name) == tuple(key.default) if isinstance(
                key.default, tuple) else getattr(m, key.name) == key.default, key.name  # fmt: skip

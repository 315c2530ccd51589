"""Scenarios: presets, TOML files, `--set` overrides, all validated into a Scenario."""

from __future__ import annotations

import copy
import os
import re
import tomllib
from pathlib import Path
from typing import Any

from beliefsim.errors import ScenarioError
from beliefsim.scenarios import toml_out
from beliefsim.scenarios.schema import from_dict
from beliefsim.scenarios.values import FilterSpec, MotionSpec, Scenario, SensorSpec

__all__ = [
    "FilterSpec",
    "MotionSpec",
    "Scenario",
    "SensorSpec",
    "apply_overrides",
    "dumps",
    "from_dict",
    "load",
    "preset_names",
    "read_preset",
    "set_values",
]


#: The shipped presets: package data beside this module (importlib.resources would add
#: some 6 ms to every start for a folder that is always on disk in an installed wheel).
_PRESETS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "presets")


def preset_names() -> tuple[str, ...]:
    """The names of the shipped presets (q1, q2a, q2b, slam)."""
    return tuple(sorted(f[:-5] for f in os.listdir(_PRESETS) if f.endswith(".toml")))


def read_preset(name: str) -> dict[str, Any]:
    """The raw TOML document of preset ``name``; ScenarioError when there is none."""
    if name not in preset_names():
        raise ScenarioError(
            "",
            f"unknown preset {name!r}: expected one of {', '.join(preset_names())} "
            "or a path to a .toml file",
        )
    with open(os.path.join(_PRESETS, f"{name}.toml"), encoding="utf-8") as f:
        text = f.read()
    return tomllib.loads(text)


def _read_file(path: Path) -> dict[str, Any]:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ScenarioError("", f"cannot read the scenario file: {e.strerror or e}") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError("", "expected a UTF-8 TOML file, got undecodable bytes") from None
    except tomllib.TOMLDecodeError as e:
        msg = " ".join(str(e).split())
        raise ScenarioError("", f"expected a TOML file, got a syntax error: {msg}") from None


_PATH_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def _split_key(key: str) -> list[str | int]:
    parts: list[str | int] = []
    for chunk in key.split("."):
        if chunk.isdigit():
            parts.append(int(chunk))
            continue
        m = _PATH_PART.match(chunk)
        if not m:
            raise ScenarioError(f"--set {key}", "expected a dotted key such as sensors[0].every")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word such as ekf is a string


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """A copy of ``raw`` with each ``dotted.key=value`` set (value parsed as TOML)."""
    pairs = []
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"--set {item}", "expected dotted.key=value")
        key, _, text = item.partition("=")
        pairs.append((key.strip(), _parse_value(text.strip())))
    return set_values(raw, pairs)


def set_values(raw: dict[str, Any], pairs: Any) -> dict[str, Any]:
    """A copy of ``raw`` with each (dotted key, value) set: the Python form of ``--set``
    (``{"filter.process_noise_scale": 4.0, "sensors[0].every": 4}``)."""
    doc = copy.deepcopy(raw)
    items = pairs.items() if isinstance(pairs, dict) else pairs
    for key, value in items:
        parts = _split_key(key)
        node: Any = doc
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = f"--set {key}"
            if isinstance(part, int):
                if not isinstance(node, list) or part >= len(node):
                    size = len(node) if isinstance(node, list) else 0
                    raise ScenarioError(where, f"expected an index below {size}, got {part}")
            elif not isinstance(node, dict):
                raise ScenarioError(where, f"expected a table at {part!r}, got a value")
            if last:
                node[part] = copy.deepcopy(value)
            else:
                if isinstance(part, str) and part not in node:
                    node[part] = {}
                node = node[part]
    return doc


def looks_like_path(spec: str) -> bool:
    """Whether ``spec`` names a file rather than a preset: it has a folder part, ends in
    .toml or starts with ``.`` or ``~``."""
    return "/" in spec or os.sep in spec or spec.endswith(".toml") or spec.startswith((".", "~"))


def load(
    spec: str,
    overrides: list[str] | None = None,
    seed: int | None = None,
    values: dict[str, Any] | None = None,
) -> Scenario:
    """A preset name, a TOML path or a record directory, with overrides and a seed, validated.

    A preset name wins over a file or folder of the same name in the current folder
    (``q2b`` is the preset; ``./q2b`` the folder): a name is a path when it looks
    like one (looks_like_path) or is no preset. A record directory stands for its
    scenario.toml.

    Errors name the source: ``my.toml: sensors[0].every: expected a positive integer, got 0``.
    """
    path = Path(spec)
    root: Path | None = None  # where [data] file names start: the scenario file's folder
    if not (spec in preset_names() and not looks_like_path(spec)) and (
        looks_like_path(spec) or path.exists()
    ):
        source = spec
        if path.is_dir():
            if not (path / "scenario.toml").is_file():
                raise ScenarioError(
                    "",
                    "cannot read the scenario file: expected a .toml file or a record "
                    "directory holding scenario.toml, got a directory without one",
                    spec,
                )
            path = path / "scenario.toml"
        try:
            raw = _read_file(path)
        except ScenarioError as e:
            raise e.with_source(source) from None
        root = path.parent
    else:
        source = f"preset {spec}" if spec in preset_names() else spec
        try:
            raw = read_preset(spec)
        except ScenarioError as e:
            raise e.with_source("") from None
    try:
        raw = apply_overrides(raw, overrides or [])
        if values:
            raw = set_values(raw, values)
        if seed is not None:
            raw["seed"] = seed
    except ScenarioError as e:
        raise e.with_source(source) from None
    return from_dict(raw, source, root)


def dumps(scenario: Scenario) -> str:
    """The resolved scenario as TOML text (the run record's scenario.toml)."""
    header = (
        "# beliefsim resolved scenario: every parameter, the seed and the filter.\n"
        "# `beliefsim run scenario.toml` reproduces the run byte for byte.\n"
    )
    return header + toml_out.dumps(scenario.to_dict())

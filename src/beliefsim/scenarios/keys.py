"""The keys of a scenario file's tables, declared once: each with its meaning and its
default. The parsers check a table against its keys (``check``: unknown keys are
refused, required ones asked for) and take each default from here (``get``);
``beliefsim keys`` lists them (``listing``), so the listing is the parser's own."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from beliefsim.scenarios.checks import table

#: a key without a default: the table must give it
REQUIRED: Any = object()


@dataclass(frozen=True)
class Key:
    name: str
    meaning: str
    default: Any = REQUIRED
    #: the listing's words for a default that is not a plain value ("the motion's")
    shown: str | None = None

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


def check(raw: Any, path: str, keys: Sequence[Key]) -> dict[str, Any]:
    """``raw`` as a table of ``keys`` (ScenarioError naming the field otherwise)."""
    required = tuple(k.name for k in keys if k.required)
    optional = tuple(k.name for k in keys if not k.required)
    return table(raw, path, required, optional)


def get(t: Mapping[str, Any], keys: Sequence[Key], name: str) -> Any:
    """``t[name]``, or the key's declared default."""
    for k in keys:
        if k.name == name:
            return t.get(name, None if k.required else k.default)
    raise KeyError(name)  # a programming error: every key a parser reads is declared


def _toml(value: Any) -> str:
    from beliefsim.scenarios.toml_out import _value

    if value is None:
        return "none"
    if isinstance(value, Mapping):
        return "{}" if not value else str(dict(value))
    return _value(value)


def listing(title: str, keys: Iterable[Key]) -> list[str]:
    """``title`` and one line per key: its name, its default (or "required"), its meaning."""
    rows = [(k.name, "required" if k.required else k.shown or f"= {_toml(k.default)}",
             k.meaning) for k in keys]  # fmt: skip
    if not rows:
        return [title, "  (no keys beyond type)"]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    return [title, *(f"  {a:<{w0}}  {b:<{w1}}  {c}" for a, b, c in rows)]

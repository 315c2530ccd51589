"""The exceptions beliefsim raises on bad input.

Every message is one line that names the field, what was expected and what came,
so the CLI can print it as it is and exit with code 2.
"""

from __future__ import annotations


class BeliefsimError(Exception):
    """Base of every error the CLI reports as bad input (exit code 2)."""


class ScenarioError(BeliefsimError):
    """A scenario file or override is invalid.

    ``field`` is the dotted path of the offending entry (``sensors[0].every``),
    ``source`` the file or preset it came from (empty when unknown).
    """

    def __init__(self, field: str, message: str, source: str = "") -> None:
        self.field = field
        self.message = message
        self.source = source
        super().__init__(self._render())

    def _render(self) -> str:
        where = f"{self.source}: " if self.source else ""
        what = f"{self.field}: " if self.field else ""
        return f"{where}{what}{self.message}"

    def with_source(self, source: str) -> ScenarioError:
        """The same error, attributed to ``source`` (a file name or preset)."""
        return ScenarioError(self.field, self.message, source)


class ModelError(BeliefsimError):
    """A model or filter was given inputs it cannot work with (shapes, types)."""


class RecordError(BeliefsimError):
    """A run record on disk is missing, malformed or cannot be written."""

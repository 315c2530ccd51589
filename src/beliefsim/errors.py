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


class ScenarioErrors(ScenarioError):
    """Several independent problems of one scenario, each a ScenarioError.

    It reads as the first (one line, so every command but ``validate`` prints one
    line) with the count of the others; ``validate`` lists them all.
    """

    def __init__(self, errors: list[ScenarioError], source: str = "") -> None:
        self.errors = [e.with_source(source) if source else e for e in errors]
        first = self.errors[0]
        self.extra = len(self.errors) - 1
        super().__init__(first.field, first.message, first.source)

    def _render(self) -> str:
        more = f" (and {self.extra} more: `beliefsim validate` lists them)" if self.extra else ""
        return super()._render() + more

    def with_source(self, source: str) -> ScenarioErrors:
        return ScenarioErrors([e.with_source(source) for e in self.errors])


class ModelError(BeliefsimError):
    """A model or filter was given inputs it cannot work with (shapes, types)."""


class NumericalError(BeliefsimError):
    """A simulation or filter left the finite numbers (overflow from huge inputs, an
    unstable model): stopped with the step and the quantity, nothing written."""


class MonteCarloError(BeliefsimError):
    """Bad Monte Carlo arguments (runs, chunk, workers)."""


class RecordError(BeliefsimError):
    """A run record on disk is missing, malformed or cannot be written."""

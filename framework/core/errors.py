"""User-facing errors.

Everything a user can get wrong (a script, a persona, a dataset, a model file, a CLI argument, a
broker URL) raises a subclass of :class:`HriError`. The CLI prints its message on one line per
problem and exits non-zero; it never shows a traceback for an :class:`HriError`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True, order=True)
class Problem:
    """One problem found in an input file, with its position (1-based line and column)."""

    file: str
    line: int
    col: int
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}: {self.message}"


class HriError(Exception):
    """An error caused by the user's input or environment; printed without a traceback."""

    exit_code: int = 2


class ValidationError(HriError):
    """One or more problems in an input file. ``str()`` gives one ``FILE:LINE:COL: msg`` per line."""

    def __init__(self, problems: Iterable[Problem]) -> None:
        self.problems: list[Problem] = sorted(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


class ConfigError(HriError):
    """A bad command-line argument, configuration value or URL."""


class ModelFileError(HriError):
    """A model file that cannot be loaded (corrupt, wrong schema version, not a model)."""


class AdaptationError(HriError):
    """Adapting the user model between talks failed (e.g. retraining refused its parameters)."""


class DatasetError(HriError):
    """A dataset file that cannot be used (missing columns, wrong types, empty)."""


class RuleError(HriError):
    """A rule that failed while the expert system evaluated a sample."""

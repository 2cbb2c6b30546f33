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


class PickledModelRefused(ModelFileError):
    """A pickled model file loaded without ``trust=True``: ``path`` and ``what`` it is, for a
    front end to say how to load or convert it in its own terms (the command line names its
    flags)."""

    #: Why a pickle is refused (the part of the message every front end shares).
    RISK = "loading a pickle can run arbitrary code, so it is refused"

    def __init__(self, path: str, version: int) -> None:
        self.path = path
        self.what = (
            "an old (format 1) pickled model file"
            if version == 1
            else "a pickled model file (a plugin model whose state is not plain data)"
        )
        super().__init__(
            f"{path}: {self.what}; {self.RISK}. If you made this file yourself: load it with "
            "trust=True, or convert it to a data-only model file once (convert_model with "
            "trust=True) or re-train it"
        )


class DatasetError(HriError):
    """A dataset file that cannot be used (missing columns, wrong types, empty)."""


class RuleError(HriError):
    """A rule that failed while the expert system evaluated a sample."""

"""A claim of the paper next to our figure, with a verdict computed by an explicit criterion.

Every experiment module turns its results into :class:`Claim` s with a function that states
its criterion in words (``criterion``) and applies it in code; nothing here is hard-coded to an
outcome. The verdicts are plain: ``holds``, ``partly holds``, ``does not hold``; a claim whose
experiment was not run (or could not be evaluated, e.g. too few data) is ``not evaluated``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

HOLDS = "holds"
PARTLY = "partly holds"
FAILS = "does not hold"
NOT_EVALUATED = "not evaluated"
VERDICTS: tuple[str, ...] = (HOLDS, PARTLY, FAILS, NOT_EVALUATED)


@dataclass(frozen=True)
class Claim:
    """One row of the report's claims table."""

    id: str
    experiment: str
    paper: str
    ours: str
    verdict: str
    criterion: str
    reason: str

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Claim:
        return cls(
            **{k: str(d[k]) for k in ("id", "experiment", "paper", "ours", "verdict", "criterion", "reason")}
        )


def grade(full: bool, partial: bool) -> str:
    """``holds`` if the full criterion is met, else ``partly holds`` if the partial one is."""
    return HOLDS if full else PARTLY if partial else FAILS

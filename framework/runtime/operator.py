"""The planner's operator hook: what a person behind the curtain (Wizard-of-Oz) can do to a run.

:class:`OperatorHooks` is the small protocol :class:`~framework.runtime.planner.Planner` calls
when an operator is attached (the web console of :mod:`framework.runtime.console` is one; a
test double is another). It imports no web code:

* :meth:`~OperatorHooks.checkpoint` at every step boundary: returns at once, unless the
  operator paused the run; then when they resume it;
* :meth:`~OperatorHooks.review` at every decide step, with the module's :class:`Proposal`:
  returns an :class:`OperatorVerdict`, the action to execute and how it was settled, per
  :data:`AUTONOMY_LEVELS` (``auto``: the module decides; ``confirm``: the operator approves or
  replaces the proposal before a deadline, after which it stands; ``manual``: the operator
  picks one of the candidates). The planner publishes the verdict as
  :class:`~framework.core.events.OperatorDecision`, right after ``DecisionMade``;
* :meth:`~OperatorHooks.intervention`: the next :class:`Intervention` to carry out while the
  talk runs (say a text now, run a registered action, stop the talk). The planner runs
  ``say``/``action`` like a parallel handler's steps (the parameters checked against the
  action's JSON Schema, as for a script's ``do`` step) and ``stop`` with
  :meth:`~framework.runtime.planner.Planner.stop` (the talk ends ``cancelled``).

Recording the operator's commands (:class:`~framework.core.events.OperatorCommand`) is the
operator's side: the console publishes one for every command it accepts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from framework.core.events import OperatorDecision

AutonomyLevel = Literal["auto", "confirm", "manual"]
#: ``auto``: the module decides; ``confirm``: the operator approves or replaces each proposal
#: before a deadline (then it stands); ``manual``: the operator picks from the candidates.
AUTONOMY_LEVELS: tuple[AutonomyLevel, ...] = ("auto", "confirm", "manual")
Verdict = Literal["auto", "approved", "replaced", "chosen", "timeout"]
InterventionKind = Literal["say", "action", "stop"]


@dataclass(frozen=True)
class Proposal:
    """The decision module's proposal at a decide step: ``chosen`` among ``candidates``, with
    the expected score (``scores``) and predicted reaction (``predicted``, label ->
    probability) per candidate where the module has them."""

    talk: int
    round: int
    candidates: tuple[str, ...]
    chosen: str
    scores: Mapping[str, float] = field(default_factory=dict)
    predicted: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    module: str = ""
    reason: str = ""

    def __post_init__(self) -> None:
        if not self.candidates or len(set(self.candidates)) != len(self.candidates):
            raise ValueError("a proposal needs distinct candidates")
        if self.chosen not in self.candidates:
            raise ValueError(f"proposed action {self.chosen!r} is not a candidate")


@dataclass(frozen=True)
class OperatorVerdict:
    """How a proposal was settled: execute ``action`` (see
    :class:`~framework.core.events.OperatorDecision` for the fields)."""

    action: str
    proposed: str
    verdict: Verdict
    autonomy: AutonomyLevel
    talk: int = 0
    round: int = 0
    operator: str = ""
    waited_s: float = 0.0

    @classmethod
    def auto(cls, proposal: Proposal, autonomy: AutonomyLevel = "auto") -> OperatorVerdict:
        """The module's proposal stands, nobody was asked."""
        return cls(
            action=proposal.chosen,
            proposed=proposal.chosen,
            verdict="auto",
            autonomy=autonomy,
            talk=proposal.talk,
            round=proposal.round,
        )

    @property
    def by_operator(self) -> bool:
        """A person settled it (approved, replaced or chosen)."""
        return self.verdict in ("approved", "replaced", "chosen")

    @property
    def overridden(self) -> bool:
        """The action executed is not the module's proposal."""
        return self.action != self.proposed

    def to_event(self) -> OperatorDecision:
        return OperatorDecision(
            talk=self.talk,
            round=self.round,
            proposed=self.proposed,
            action=self.action,
            verdict=self.verdict,
            autonomy=self.autonomy,
            operator=self.operator,
            waited_s=round(self.waited_s, 3),
        )


@dataclass(frozen=True)
class Intervention:
    """Something the operator wants done now: ``say`` (``text``), ``action`` (``action`` with
    its already validated ``params``) or ``stop`` (end the talk)."""

    command: InterventionKind
    operator: str = ""
    text: str = ""
    action: str = ""
    params: Mapping[str, Any] = field(default_factory=dict)


class OperatorHooks(Protocol):
    """What the planner calls when an operator is attached (see the module docs)."""

    async def checkpoint(self) -> float:
        """At a step boundary: at once unless paused, else when resumed (the seconds paused)."""
        ...

    async def review(self, proposal: Proposal) -> OperatorVerdict:
        """The action to take for ``proposal`` and how it was settled."""
        ...

    async def intervention(self) -> Intervention:
        """The next intervention to carry out (waits until there is one)."""
        ...

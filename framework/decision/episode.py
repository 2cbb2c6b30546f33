"""One talk's decision loop: the round semantics every path shares.

A talk is a sequence of rounds (the robot asks, the user answers until silence) with decision
points between them. :class:`Episode` keeps what the rounds and decisions of one talk mean, for
whoever drives them: the live planner (script steps on the bus), the simulator's batch talks and
its Gymnasium environment all go through the same four calls:

1. :meth:`Episode.context` - the decision context at a decision point (the last round's
   observation, the robot's expressive state, the candidates);
2. :meth:`Episode.decided` - a decision was taken (it is now pending);
3. :meth:`Episode.observed` - a round ended: its observation becomes the state, and every
   pending decision is scored exactly once: the reward of Eq. 1 from the round before the
   decision to this one, and the label of the episode's :data:`Judge` where there is one (the
   simulated user's expert system; a real robot has none);
4. the scored :class:`DecisionRecord` objects go to the decision module's ``feedback``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from framework.decision.module import Decision, DecisionContext, Feedback
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.observation import RoundObservation
from framework.interaction.reward import PAPER_REWARD, RewardFunction

#: Labels the outcome of a decision (``good`` / ``bad`` / ``neutral``), or None if it cannot.
Judge = Callable[[Feedback], str | None]


@dataclass
class DecisionRecord:
    """One decision and, once the next round ended, its feedback."""

    round: int
    context: DecisionContext
    decision: Decision
    feedback: Feedback | None = None


@dataclass
class Episode:
    """The decisions and rounds of one talk (see the module docs)."""

    talk: int = 0
    person: str = ""
    reward: RewardFunction = PAPER_REWARD
    judge: Judge | None = None
    #: Decisions in the whole talk, where the driver knows it (a batch talk of fixed length, a
    #: script whose decisions can be counted before it runs): decision contexts then carry
    #: ``rounds_left``, the decisions left including this one (multi-step MPC clips its horizon
    #: to it).
    decisions_per_talk: int | None = None
    #: The last round's observation (None before the first round ended).
    observation: RoundObservation | None = None
    #: Rounds completed so far (= the number of the next round).
    rounds: int = 0
    decisions: list[DecisionRecord] = field(default_factory=list)
    _pending: list[DecisionRecord] = field(default_factory=list, repr=False)

    def context(
        self,
        robot: ExpressiveState,
        candidates: Sequence[str] = ADAPTIVE_ACTIONS,
        variables: Mapping[str, Any] | None = None,
    ) -> DecisionContext:
        """The decision context now: the last round's observation and the robot's state (and,
        when the episode knows how many decisions the talk has, how many are left)."""
        total = self.decisions_per_talk
        left = None if total is None else max(1, total - len(self.decisions))
        return DecisionContext(
            observation=self.observation or RoundObservation(),
            robot_state=robot,
            candidates=tuple(candidates),
            talk=self.talk,
            round=self.rounds,
            person=self.person,
            variables=dict(variables or {}),
            rounds_left=left,
        )

    def decided(self, context: DecisionContext, decision: Decision) -> DecisionRecord:
        """Record a decision taken in ``context``; it is scored when the next round ends."""
        record = DecisionRecord(round=context.round, context=context, decision=decision)
        self.decisions.append(record)
        self._pending.append(record)
        return record

    def observed(self, observation: RoundObservation) -> list[DecisionRecord]:
        """A round ended with ``observation``: score the pending decisions (once each) and return
        them, in the order they were taken."""
        scored, self._pending = self._pending, []
        for record in scored:
            ctx = record.context
            feedback = Feedback(
                context=ctx,
                action=record.decision.action,
                after=observation,
                reward=float(self.reward(ctx.observation, observation)),
            )
            if self.judge is not None:
                label = self.judge(feedback)
                if label is not None:
                    feedback = _with_label(feedback, label)
            record.feedback = feedback
        self.observation = observation
        self.rounds += 1
        return scored


def _with_label(feedback: Feedback, label: str) -> Feedback:
    """``feedback`` with ``label``, keeping its already computed sample columns."""
    out = dataclasses.replace(feedback, label=label)
    if "sample" in feedback.__dict__:
        out.__dict__["sample"] = feedback.__dict__["sample"]
    return out

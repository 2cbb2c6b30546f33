"""One simulated talk without a bus (the paper's ``simulate`` in Algorithm 2).

The robot asks, the user answers: round 0 is the opening answer (no decision yet); before each
of the following ``rounds`` questions the policy chooses an adaptive action, the robot applies
it, the user answers, and the round's :class:`~framework.decision.episode.Episode` scores the
action once (the reward of Eq. 1 and the expert system's label), exactly as the live planner's
episode does. Each sample's "before" part is the previous sample's "after" part.

:class:`SimulatedTalk` is the step-by-step form (the Gymnasium environment drives it one action
at a time); :func:`simulate_talk` runs a whole talk with a policy (the dataset generator and the
paper's experiments).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from framework.decision.episode import DecisionRecord, Episode
from framework.decision.module import Decision, DecisionContext
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation, observe_round
from framework.interaction.reward import PAPER_REWARD, RewardFunction
from simulator.user.simulated_user import SimulatedUser, TimedEvent

Policy = Callable[[DecisionContext], Decision]


@dataclass(frozen=True)
class Sample:
    """One labelled sample: state before, the robot's state and action, what was seen after."""

    round: int
    before: RoundObservation
    robot_before: ExpressiveState
    action: str
    after: RoundObservation
    label: str
    reward: float
    features: np.ndarray

    @classmethod
    def of(cls, record: DecisionRecord) -> Sample:
        """The sample of a scored decision (its feedback's columns, computed once)."""
        fb = record.feedback
        assert fb is not None and fb.label is not None, "a simulated decision is scored and labelled"
        ctx = fb.context
        return cls(
            round=record.round,
            before=ctx.observation,
            robot_before=ctx.robot_state,
            action=fb.action,
            after=fb.after,
            label=fb.label,
            reward=fb.reward,
            features=fb.sample,
        )


def observe_answer(events: Sequence[TimedEvent]) -> RoundObservation:
    """The observation of one answer (its duration is the time of the final silence)."""
    duration = events[-1][0] if events else 0.0
    return observe_round(events, duration)


class SimulatedTalk:
    """A talk with a simulated user, one decision at a time (see the module docs)."""

    def __init__(
        self,
        user: SimulatedUser,
        *,
        gaze_strategy: str = "human",
        talk: int = 0,
        prompts: Sequence[str] | None = None,
        reward: RewardFunction = PAPER_REWARD,
        robot: ExpressiveState | None = None,
        rounds: int | None = None,
    ) -> None:
        self.user = user
        self.prompts = list(prompts or ())
        self.robot = (robot or ExpressiveState()).with_gaze_strategy(gaze_strategy)
        self.episode = Episode(
            talk=talk,
            person=user.person_id,
            reward=reward,
            judge=user.judge_feedback,
            decisions_per_talk=rounds,
        )
        user.start_talk(talk, gaze_strategy)
        self._answer(None)  # round 0: the opening answer

    def prompt(self, i: int) -> str:
        """The text of question ``i`` (the simulated user does not depend on it)."""
        return self.prompts[i % len(self.prompts)] if self.prompts else f"question {i}"

    @property
    def observation(self) -> RoundObservation:
        """The last round's observation (what a decision module's context holds)."""
        assert self.episode.observation is not None
        return self.episode.observation

    def context(self) -> DecisionContext:
        """The decision context before the next question."""
        return self.episode.context(self.robot)

    def step(self, decision: Decision | str) -> DecisionRecord:
        """Apply ``decision``'s action, let the user answer the next question; the scored record."""
        if isinstance(decision, str):
            decision = Decision(action=decision)
        record = self.episode.decided(self.context(), decision)
        self.robot = self.robot.apply(decision.action)
        self._answer(decision.action)
        return record

    def _answer(self, action: str | None) -> None:
        events = self.user.answer(self.prompt(self.episode.rounds), self.robot, action)
        self.episode.observed(observe_answer(events))


def simulate_talk(
    user: SimulatedUser,
    policy: Policy,
    *,
    rounds: int = 12,
    gaze_strategy: str = "human",
    talk: int = 0,
    prompts: Sequence[str] | None = None,
    reward: RewardFunction = PAPER_REWARD,
    robot: ExpressiveState | None = None,
) -> list[Sample]:
    """Run one talk of ``rounds`` decisions with ``user``; returns ``rounds`` samples.

    ``policy`` maps a :class:`DecisionContext` to a :class:`Decision` (e.g. ``lambda ctx:
    decide_now(module, ctx)``). ``prompts`` are the questions' texts (the user ignores them).
    """
    sim = SimulatedTalk(
        user,
        gaze_strategy=gaze_strategy,
        talk=talk,
        prompts=prompts,
        reward=reward,
        robot=robot,
        rounds=rounds,
    )
    return [Sample.of(sim.step(policy(sim.context()))) for _ in range(rounds)]

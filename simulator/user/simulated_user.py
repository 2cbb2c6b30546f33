"""The simulated-user interface: what the simulated Pepper asks of the person it talks to.

One implementation serves both paths (SPEC "one simulated user, two paths"): the simulated
Pepper calls it live, round by round, through the bus; the dataset generator calls it in a
batch loop. With the same seed and the same actions both produce the same rounds.

A talk is a sequence of answers. For every question the robot asks, :meth:`SimulatedUser.answer`
returns the user's timed perception events (relative to the moment the robot finished
asking), ending with a :class:`~framework.core.events.SilenceDetected`. ``action`` is the adaptive
action the robot applied since the previous answer (None before the first decision); the
user's reaction to it shows in this answer (the sample's 'after' part).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from framework.core.events import Event
from framework.decision.module import Feedback
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation

TimedEvent = tuple[float, Event]


class SimulatedUser(ABC):
    """A simulated person: persona parameters, personal preferences, a seeded RNG."""

    #: Persona name (e.g. ``talkative``) and individual id, for logs and dataset metadata.
    persona: str = ""
    individual: str = ""

    @property
    def person_id(self) -> str:
        """The person's id in contexts and logs: the persona, ``persona#individual`` for an
        individual."""
        return f"{self.persona}#{self.individual}" if self.individual not in ("", None) else self.persona

    def start_talk(self, talk: int, gaze_strategy: str) -> None:  # noqa: B027
        """A new talk with this person starts (the robot uses ``gaze_strategy``)."""

    @abstractmethod
    def answer(self, prompt: str, robot: ExpressiveState, action: str | None) -> list[TimedEvent]:
        """The user's answer to ``prompt`` as timed perception events, ending with silence."""

    @abstractmethod
    def judge(
        self, before: RoundObservation, robot_before: ExpressiveState, action: str, after: RoundObservation
    ) -> str:
        """The expert-system label (``good``/``bad``/``neutral``) of ``action``."""

    def judge_feedback(self, feedback: Feedback) -> str:
        """The label of a decision's outcome (a :data:`framework.decision.episode.Judge`)."""
        ctx = feedback.context
        return self.judge(ctx.observation, ctx.robot_state, feedback.action, feedback.after)

"""The simulated user: the generator (Markov gaze, emotion model) joined with the expert system.

:func:`create_user` is what the simulated Pepper (live path) and the dataset generator (batch
path) both use, so a live run and a batch simulation with the same seed and the same actions
produce the same rounds and labels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from framework.decision.module import Feedback
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation
from simulator.behaviour.generator import Generator, RoundTruth
from simulator.behaviour.persona import Persona, load_persona
from simulator.expert_system.engine import Judgement, RuleEngine, engine_for, persona_rules
from simulator.user.simulated_user import SimulatedUser, TimedEvent


class PersonaUser(SimulatedUser):
    """A person of a persona (or an individual sampled from it), judged by the persona's rules."""

    def __init__(
        self,
        persona: Persona,
        *,
        seed: int = 0,
        rules: RuleEngine | None = None,
        per_round_streams: bool = False,
    ) -> None:
        self.profile = persona
        self.persona = persona.name
        self.individual = persona.individual
        self.seed = int(seed)
        self.generator = Generator(persona, seed, per_round_streams=per_round_streams)
        self.rules = rules if rules is not None else engine_for(persona_rules(persona))
        self._last_robot: ExpressiveState | None = None
        self.last_judgement: Judgement | None = None

    def start_talk(self, talk: int, gaze_strategy: str) -> None:
        self._last_robot = None
        self.generator.start_talk(talk, gaze_strategy, ExpressiveState(gaze_strategy=gaze_strategy))

    def answer(self, prompt: str, robot: ExpressiveState, action: str | None) -> list[TimedEvent]:
        """The answer's timed events; ``prompt`` is ignored (any script gives the same rounds)."""
        before = self._last_robot if self._last_robot is not None else robot
        if action is None and self._last_robot is None:
            # first answer of the talk: the mood starts from the robot's actual state
            self.generator.start_talk_state(robot)
        self._last_robot = robot
        return self.generator.answer(before, robot, action)

    @property
    def last_truth(self) -> RoundTruth | None:
        return self.generator.last_truth

    def judge(
        self, before: RoundObservation, robot_before: ExpressiveState, action: str, after: RoundObservation
    ) -> str:
        j = self.rules.judge(before, robot_before, action, after)
        self.last_judgement = j
        return j.label

    def judge_features(
        self,
        before: RoundObservation,
        robot_before: ExpressiveState,
        action: str,
        after: RoundObservation,
        features: Any,
    ) -> str:
        """:meth:`judge` with the sample's 51-column vector already computed (batch path)."""
        j = self.rules.judge(before, robot_before, action, after, features)
        self.last_judgement = j
        return j.label

    def judge_feedback(self, feedback: Feedback) -> str:
        """:meth:`judge` on the feedback's sample columns (computed once, shared with learning)."""
        ctx = feedback.context
        return self.judge_features(
            ctx.observation, ctx.robot_state, feedback.action, feedback.after, feedback.sample
        )

    def explain(
        self, before: RoundObservation, robot_before: ExpressiveState, action: str, after: RoundObservation
    ) -> Judgement:
        return self.rules.judge(before, robot_before, action, after)


def create_user(
    persona: str = "talkative",
    individual: int | None = None,
    seed: int = 0,
    *,
    rules: str | Path | None = None,
    per_round_streams: bool = False,
) -> PersonaUser:
    """A simulated user of ``persona`` (a shipped name or a persona file path).

    ``individual`` samples a specific person whose preferences deviate from the persona's
    (:meth:`Persona.sample_individual`); ``rules`` overrides the persona's rule file;
    ``per_round_streams``: common random numbers for paired comparisons (see
    :mod:`simulator.behaviour.generator`).
    """
    p = load_persona(persona)
    if individual is not None:
        p = p.sample_individual(int(individual))
    engine = engine_for(rules) if rules is not None else engine_for(persona_rules(p))
    return PersonaUser(p, seed=seed, rules=engine, per_round_streams=per_round_streams)

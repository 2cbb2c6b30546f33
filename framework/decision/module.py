"""The pluggable adaptive decision interface.

At a decision point the planner builds a :class:`DecisionContext` (the perceived state before
the action, the robot's expressive state, the candidate adaptive actions) and awaits
:meth:`DecisionModule.decide`. After the next round it calls :meth:`DecisionModule.feedback`
with what was observed before and after the chosen action (the paper's
``apply_user_feedback``), and at the end of a talk :meth:`DecisionModule.end_talk` (where
learning modules adapt). Only ``decide`` is required; the rest are optional lifecycle hooks.

Modules are registered by name in :data:`DECISION_MODULES` (``@register_decision_module``),
and third-party modules are found through the ``adaptive_hri.decision_modules`` entry point
group, exactly like actions.
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, TypeVar

import numpy as np

from framework.core.registry import DECISION_MODULES_GROUP, Plugin, Registry
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.features import sample_vector, state_vector
from framework.interaction.observation import RoundObservation


@dataclass(frozen=True)
class DecisionContext:
    """Everything a decision module may use to choose an adaptive action."""

    observation: RoundObservation
    robot_state: ExpressiveState
    candidates: tuple[str, ...] = ADAPTIVE_ACTIONS
    talk: int = 0
    round: int = 0
    person: str = ""
    variables: dict[str, Any] = field(default_factory=dict)
    #: decisions left in this talk including this one, where the caller knows it (a batch
    #: simulation of a fixed number of rounds does); multi-step MPC clips its horizon to it
    rounds_left: int | None = None

    @property
    def state(self) -> np.ndarray:
        """The 37 state feature columns (see :mod:`framework.interaction.features`)."""
        return state_vector(self.observation, self.robot_state)

    def to_dict(self) -> dict[str, Any]:
        d = {
            "observation": self.observation.to_dict(),
            "robot_state": self.robot_state.to_dict(),
            "candidates": list(self.candidates),
            "talk": self.talk,
            "round": self.round,
            "person": self.person,
        }
        if self.rounds_left is not None:
            d["rounds_left"] = self.rounds_left
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DecisionContext:
        return cls(
            observation=RoundObservation.from_dict(d["observation"]),
            robot_state=ExpressiveState.from_dict(d["robot_state"]),
            candidates=tuple(d.get("candidates", ADAPTIVE_ACTIONS)),
            talk=int(d.get("talk", 0)),
            round=int(d.get("round", 0)),
            person=str(d.get("person", "")),
            rounds_left=None if d.get("rounds_left") is None else int(d["rounds_left"]),
        )


@dataclass(frozen=True)
class Decision:
    """The chosen action, with what the module predicted for every candidate."""

    action: str
    scores: dict[str, float] = field(default_factory=dict)
    predicted: dict[str, dict[str, float]] = field(default_factory=dict)
    reason: str = ""
    plan: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "action": self.action,
            "scores": self.scores,
            "predicted": self.predicted,
            "reason": self.reason,
            "plan": list(self.plan),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Decision:
        return cls(
            action=str(d["action"]),
            scores=dict(d.get("scores", {})),
            predicted=dict(d.get("predicted", {})),
            reason=str(d.get("reason", "")),
            plan=tuple(d.get("plan", ())),
        )


@dataclass(frozen=True)
class Feedback:
    """What happened after a decision: observations before and after, the reward of Eq. 1
    (computed once, by the :class:`~framework.decision.episode.Episode`) and, where something
    judges reactions (the simulated user's expert system), the label."""

    context: DecisionContext
    action: str
    after: RoundObservation
    reward: float
    label: str | None = None

    @cached_property
    def sample(self) -> np.ndarray:
        """The 51 feature columns of this outcome (computed once, on first use)."""
        return sample_vector(self.context.observation, self.context.robot_state, self.action, self.after)


class DecisionModule(Plugin, ABC):
    """Chooses an adaptive action at each decision point. Only :meth:`decide` is required.

    Construction does no work (scikit-learn style); :meth:`setup` loads models or connects.
    """

    async def setup(self) -> None:  # noqa: B027 - optional hook
        """Load models, connect to services; called once before the first decision."""

    @abstractmethod
    async def decide(self, context: DecisionContext) -> Decision:
        """Choose one of ``context.candidates``."""

    async def feedback(self, feedback: Feedback) -> None:  # noqa: B027 - optional hook
        """The outcome of the last decision (the paper's ``apply_user_feedback``)."""

    async def end_talk(self, talk: int) -> None:  # noqa: B027 - optional hook
        """A talk (one run of the script with one person) ended: adapt here."""

    async def shutdown(self) -> None:  # noqa: B027 - optional hook
        """Release resources."""


DecisionFactory = Callable[..., DecisionModule]
DECISION_MODULES: Registry[DecisionFactory] = Registry("decision module", DECISION_MODULES_GROUP)

D = TypeVar("D", bound=type[DecisionModule])


def register_decision_module(cls: D) -> D:
    """Class decorator: make a decision module available by its ``name``."""
    return DECISION_MODULES.register_class(cls)


def decide_now(module: DecisionModule, context: DecisionContext) -> Decision:
    """Call ``module.decide`` from synchronous code (the simulator's batch path).

    A module whose ``decide`` never suspends (random, fixed, MPC over a local model) is driven
    directly, with no event loop; one that does suspend (e.g. a remote module) runs on a
    private event loop.
    """
    coro = module.decide(context)
    try:
        coro.send(None)
    except StopIteration as stop:
        result: Decision = stop.value
        return result
    coro.close()
    loop = asyncio.new_event_loop()
    try:
        return loop.run_until_complete(module.decide(context))
    finally:
        loop.close()

"""Baseline decision modules: uniformly random, and a fixed sequence of actions."""

from __future__ import annotations

import random
from collections.abc import Sequence

from framework.core.errors import ConfigError
from framework.decision.module import (
    Decision,
    DecisionContext,
    DecisionModule,
    register_decision_module,
)
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS


@register_decision_module
class RandomDecision(DecisionModule):
    """Uniformly random choice among the candidates (the paper's exploration policy)."""

    name = "random"

    def __init__(self, seed: int | None = 0) -> None:
        self.seed = seed
        self._rng = random.Random(seed)

    async def decide(self, context: DecisionContext) -> Decision:
        action = self._rng.choice(list(context.candidates))
        return Decision(action=action, reason="random choice")


@register_decision_module
class FixedPolicyDecision(DecisionModule):
    """A fixed sequence of actions, cycled (``nothing`` forever by default)."""

    name = "fixed"

    def __init__(self, actions: Sequence[str] = ("nothing",), seed: int | None = None) -> None:
        bad = [a for a in actions if a not in ADAPTIVE_ACTIONS]
        if not actions or bad:
            raise ConfigError(f"fixed policy: unknown actions {bad} (known: {', '.join(ADAPTIVE_ACTIONS)})")
        self.actions = tuple(actions)
        self._i = 0

    async def decide(self, context: DecisionContext) -> Decision:
        for _ in range(len(self.actions)):
            action = self.actions[self._i % len(self.actions)]
            self._i += 1
            if action in context.candidates:
                return Decision(action=action, reason="fixed policy")
        return Decision(action=context.candidates[0], reason="fixed policy (fallback)")

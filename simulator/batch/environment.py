"""The simulated job interview as a Gymnasium environment, for reinforcement learning.

The paper names "compare the proposed approach with reinforcement learning algorithms" as its
next step; this environment lets any Gymnasium-compatible learner talk to the same simulated
user the MPC module is evaluated on.

* **episode** = one talk with one simulated person: the greeting answer (round 0) gives the
  first observation, then ``rounds`` (default 12) decisions, one before each question;
* **observation** = the 37 state feature columns (:data:`framework.interaction.features.STATE_NAMES`) of
  the last round and the robot's current expressive state, as a ``Box`` with the schema's
  ranges (float32; the question count is clipped to its schema maximum);
* **action** = ``Discrete(14)``, an index into
  :data:`~framework.interaction.expressive_state.ADAPTIVE_ACTIONS`;
* **reward** = Eq. 1 (:data:`framework.interaction.reward.PAPER_REWARD` unless another
  :class:`~framework.interaction.reward.RewardFunction` is given) of the change from the round before the
  action to the round after it;
* ``info`` has the action's name, the expert system's label, the round and the person.

Registered as ``adaptive_hri/HriInterview-v0`` (``gymnasium.make("adaptive_hri/HriInterview-v0")``).

Seeding: ``reset(seed=s)`` seeds the environment's generator, which draws the person's seed and
(unless fixed) the robot's gaze strategy for the talk, as Algorithm 2 does per simulation. The
same seed and the same actions give the same observations and rewards. ``reset(options=...)``
can pin ``user_seed`` and ``gaze_strategy`` (to replay the exact people an MPC evaluation met).

An episode is a :class:`~simulator.batch.talk.SimulatedTalk`, the same talk loop that
``simulate_talk`` (the dataset generator, the paper's experiments) runs, scored by the same
:class:`~framework.decision.episode.Episode` as the live planner, so an RL policy and the MPC
module face the identical simulated user.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from framework.core.errors import ConfigError
from framework.core.events import GAZE_STRATEGIES
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.features import FEATURES, N_STATE
from framework.interaction.observation import RoundObservation
from framework.interaction.reward import PAPER_REWARD, RewardFunction
from simulator.batch.talk import SimulatedTalk
from simulator.user.simulated_user import SimulatedUser

UserFactory = Callable[..., SimulatedUser]

_STATE_FEATURES = [f for f in FEATURES if f.part == "state"]
OBS_LOW = np.array([f.low for f in _STATE_FEATURES], dtype=np.float32)
OBS_HIGH = np.array([f.high for f in _STATE_FEATURES], dtype=np.float32)


def _default_factory() -> UserFactory:
    from simulator.user.persona_user import create_user  # heavy: durable_rules; only without a factory

    return create_user


class HriInterviewEnv(gym.Env[np.ndarray, np.int64]):
    """One simulated talk per episode; the agent chooses the robot's adaptive action per round."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        persona: str = "talkative",
        individual: int | None = None,
        *,
        rounds: int = 12,
        gaze_strategy: str | None = None,
        reward: RewardFunction = PAPER_REWARD,
        user_factory: UserFactory | None = None,
    ) -> None:
        if rounds < 1:
            raise ConfigError("rounds must be at least 1")
        if gaze_strategy is not None and gaze_strategy not in GAZE_STRATEGIES:
            raise ConfigError(
                f"unknown gaze strategy {gaze_strategy!r} (known: {', '.join(GAZE_STRATEGIES)})"
            )
        self.persona = persona
        self.individual = individual
        self.rounds = rounds
        self.gaze_strategy = gaze_strategy
        self.reward_function = reward
        self._factory = user_factory
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, shape=(N_STATE,), dtype=np.float32)
        self.action_space = spaces.Discrete(len(ADAPTIVE_ACTIONS))
        self._talk: SimulatedTalk | None = None
        self._round = 0

    # ------------------------------------------------------------------ helpers
    def _observe(self) -> np.ndarray:
        assert self._talk is not None
        v = self._talk.context().state.astype(np.float32)
        return np.clip(v, OBS_LOW, OBS_HIGH)

    @property
    def observation(self) -> RoundObservation:
        """The last round's observation (what a decision module's context would hold)."""
        if self._talk is None:
            raise RuntimeError("call reset() first")
        return self._talk.observation

    @property
    def robot_state(self) -> ExpressiveState:
        return self._talk.robot if self._talk is not None else ExpressiveState()

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        opts = dict(options or {})
        user_seed = (
            int(opts["user_seed"]) if "user_seed" in opts else int(self.np_random.integers(0, 2**31 - 1))
        )
        strategy = opts.get("gaze_strategy") or self.gaze_strategy
        if strategy is None:
            strategy = GAZE_STRATEGIES[int(self.np_random.integers(0, len(GAZE_STRATEGIES)))]
        if strategy not in GAZE_STRATEGIES:
            raise ConfigError(f"unknown gaze strategy {strategy!r}")
        individual = opts.get("individual", self.individual)
        factory = self._factory or _default_factory()
        user = factory(self.persona, individual, user_seed)
        self._talk = SimulatedTalk(
            user,
            gaze_strategy=str(strategy),
            talk=int(opts.get("talk", 0)),
            reward=self.reward_function,
            rounds=self.rounds,
        )
        self._round = 0
        info = {
            "user_seed": user_seed,
            "gaze_strategy": strategy,
            "persona": self.persona,
            "individual": individual,
            "round": 0,
        }
        return self._observe(), info

    def step(self, action: np.int64 | int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._talk is None:
            raise RuntimeError("call reset() before step()")
        if self._round >= self.rounds:
            raise RuntimeError("episode is over; call reset()")
        a = int(action)
        if not 0 <= a < len(ADAPTIVE_ACTIONS):
            raise ValueError(f"action {action!r} outside Discrete({len(ADAPTIVE_ACTIONS)})")
        self._round += 1
        name = ADAPTIVE_ACTIONS[a]
        feedback = self._talk.step(name).feedback
        assert feedback is not None
        terminated = self._round >= self.rounds
        info = {"action": name, "label": feedback.label, "round": self._round}
        return self._observe(), feedback.reward, terminated, False, info


ENV_ID = "adaptive_hri/HriInterview-v0"
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="simulator.batch.environment:HriInterviewEnv")

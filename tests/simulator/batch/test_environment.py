"""The Gymnasium environment: API conformance, determinism, reward = Eq. 1, same user as simulate_talk."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from framework.core.errors import ConfigError
from framework.decision.module import Decision
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.interaction.features import N_STATE, state_vector
from framework.interaction.reward import PAPER_REWARD, RewardFunction
from simulator.batch.environment import HriInterviewEnv
from simulator.batch.talk import simulate_talk
from simulator.user.persona_user import create_user


def test_passes_gymnasium_env_checker() -> None:
    env = HriInterviewEnv()
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (N_STATE,)
    assert isinstance(env.action_space, gym.spaces.Discrete) and env.action_space.n == len(ADAPTIVE_ACTIONS)


def test_registered_id_makes_the_env() -> None:
    env = gym.make("adaptive_hri/HriInterview-v0", rounds=3)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (N_STATE,)
    env.close()


def _rollout(
    env: HriInterviewEnv, seed: int, actions: list[int]
) -> tuple[list[np.ndarray], list[float], list[str]]:
    obs, _ = env.reset(seed=seed)
    observations, rewards, labels = [obs], [], []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        observations.append(obs)
        rewards.append(r)
        labels.append(info["label"])
    return observations, rewards, labels


def test_episode_is_12_rounds_and_deterministic_per_seed() -> None:
    env = HriInterviewEnv()
    actions = [int(a) for a in np.random.default_rng(0).integers(0, 14, size=12)]
    o1, r1, l1 = _rollout(env, 11, actions)
    o2, r2, l2 = _rollout(HriInterviewEnv(), 11, actions)
    assert r1 == r2 and l1 == l2
    assert all(np.array_equal(a, b) for a, b in zip(o1, o2, strict=True))
    o3, r3, _ = _rollout(env, 12, actions)
    assert r3 != r1  # another seed: another person
    # the 12th step terminates; a 13th is refused
    env.reset(seed=1)
    for i in range(12):
        _, _, terminated, truncated, _ = env.step(0)
        assert terminated == (i == 11) and not truncated
    with pytest.raises(RuntimeError):
        env.step(0)


def test_reward_is_eq1_of_the_round_change() -> None:
    env = HriInterviewEnv(gaze_strategy="stare")
    env.reset(seed=3)
    for a in (1, 5, 13, 0):
        before = env.observation
        obs, r, *_ = env.step(a)
        assert r == pytest.approx(PAPER_REWARD(before, env.observation))
        assert np.allclose(
            obs, np.clip(state_vector(env.observation, env.robot_state), 0, 20).astype(np.float32)
        )
    # a per-user reward function is used as given
    only_happy = RewardFunction(
        alpha={
            "happy": 1.0,
            "angry": 0.0,
            "disgust": 0.0,
            "fear": 0.0,
            "sad": 0.0,
            "surprise": 0.0,
            "neutral": 0.0,
        },
        beta={g: 0.0 for g in ("contact", "down", "up", "left", "right", "diagonal")},
    )
    env2 = HriInterviewEnv(reward=only_happy)
    env2.reset(seed=3)
    before = env2.observation
    _, r, *_ = env2.step(2)
    after = env2.observation
    assert r == pytest.approx(after.emotions.get("happy", 0.0) - before.emotions.get("happy", 0.0))


def test_same_person_as_simulate_talk() -> None:
    """A fixed action sequence gives the same rewards and labels as the batch simulator."""
    actions = [
        "louder",
        "gesture_vivid",
        "nothing",
        "slower",
        "gaze_off",
        "pitch_higher",
        "movements_off",
        "quieter",
        "gesture_calm",
        "faster",
        "gaze_on",
        "nothing",
    ]
    it = iter(actions)
    samples = simulate_talk(
        create_user("talkative", None, 777),
        lambda ctx: Decision(action=next(it)),
        rounds=12,
        gaze_strategy="random",
        talk=0,
    )
    env = HriInterviewEnv()
    env.reset(seed=0, options={"user_seed": 777, "gaze_strategy": "random"})
    for s, a in zip(samples, actions, strict=True):
        _, r, _, _, info = env.step(ADAPTIVE_ACTIONS.index(a))
        assert r == pytest.approx(s.reward)
        assert info["label"] == s.label


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError):
        HriInterviewEnv(rounds=0)
    with pytest.raises(ConfigError):
        HriInterviewEnv(gaze_strategy="glare")
    env = HriInterviewEnv()
    with pytest.raises(RuntimeError):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(14)

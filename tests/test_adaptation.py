"""Online adaptation between talks: strategies, determinism, off-loop retraining, and that it
raises the reward for simulated individuals who differ from the base persona."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest
from model_data import small_dataset

from framework.adaptation import AdaptationConfig, Adapter, VotingEnsemble
from framework.clock import VirtualClock, WallClock
from framework.decision import DecisionContext, Feedback, decide_now
from framework.errors import ConfigError
from framework.mpc import MPCDecision
from framework.training import train_model
from framework.user_models import LightGBMModel, UserModel
from simulator.simulation import simulate_talk
from simulator.users import create_user


@pytest.fixture(scope="module")
def base() -> tuple[UserModel, Any]:
    ds = small_dataset(150)
    return train_model(ds, "lgbm", {"n_estimators": 30}, test_size=None).model, ds


def _feedback(s: Any) -> Feedback:
    return Feedback(DecisionContext(s.before, s.robot_before), s.action, s.after, s.reward, s.label)


def _run(mpc: MPCDecision, individual: int, talks: int) -> np.ndarray:
    """Talks with one simulated person; adapt between them. Mean Eq.-1 reward per talk."""
    user = create_user("talkative", individual, seed=individual)
    means = []
    for t in range(talks):
        samples = simulate_talk(user, lambda c: decide_now(mpc, c), talk=t)
        for s in samples:
            mpc.apply_user_feedback(_feedback(s))
        means.append(float(np.mean([s.reward for s in samples])))
        mpc.adapt_now(t)
    return np.array(means)


def test_adaptation_raises_the_reward_for_individuals(base: Any) -> None:
    model, ds = base
    adapted, fixed = [], []
    for individual in (0, 1, 2, 3, 4, 7):  # each deviates from the persona in 1-2 preferences
        adapted.append(_run(MPCDecision(model=model, adapt=True, base_dataset=ds,
                                        adapt_options={"base_samples": 500}), individual, 16))
        fixed.append(_run(MPCDecision(model=model), individual, 16))
    a, f = np.mean(adapted, axis=0), np.mean(fixed, axis=0)
    # the same people, the same talk seeds: after adaptation the MPC earns more than without it
    assert a[-8:].mean() > f[-8:].mean(), (a, f)  # measured: +0.010 per round (~20%)
    assert a[:1].mean() == pytest.approx(f[:1].mean())  # identical before the first adaptation


@pytest.mark.parametrize("strategy", ["retrain", "ensemble", "continue", "refit"])
def test_strategies_build_a_working_model(strategy: str, base: Any) -> None:
    model, ds = base
    mpc = MPCDecision(model=model, adapt=True, base_dataset=ds, adapt_strategy=strategy,
                      adapt_options={"base_samples": 300, "continue_rounds": 5})
    _run(mpc, 3, 2)
    adapted = mpc.user_model
    assert adapted is not model
    X = ds.model_inputs()[:50]
    assert adapted.predict_proba(X).shape == (50, 3)
    if strategy == "ensemble":
        assert isinstance(adapted, VotingEnsemble) and len(adapted.members_) == 3  # base + 2 talks
    if strategy == "continue":
        assert isinstance(adapted, LightGBMModel)
        assert adapted.booster_.num_trees() == model.booster_.num_trees() + 2 * 5 * 3
    if strategy == "refit":
        assert adapted.booster_.num_trees() == model.booster_.num_trees()


def test_weights_and_bootstrap_sizes(base: Any) -> None:
    model, ds = base
    adapter = Adapter(model, ds, AdaptationConfig(base_samples=123, base_weight=0.05, new_weight=1.0), seed=4)
    adapter.add(ds.model_inputs()[:12], ds.y[:12])
    X, y, w = adapter._training_set(ds.model_inputs()[:12], adapter._talk_y[0], talk=0)
    assert len(y) == 12 + 123
    assert (w[:12] == 1.0).all() and (w[12:] == 0.05).all()
    X2, _, _ = adapter._training_set(ds.model_inputs()[:12], adapter._talk_y[0], talk=0)
    assert np.array_equal(X, X2)  # the bootstrap is seeded by (seed, talk)


def test_adaptation_is_deterministic_in_virtual_time(base: Any) -> None:
    model, ds = base

    def once() -> np.ndarray:
        mpc = MPCDecision(model=model, adapt=True, base_dataset=ds, adapt_options={"base_samples": 300},
                          clock=VirtualClock())
        user = create_user("talkative", 2, seed=2)

        async def main() -> None:
            await mpc.setup()
            for t in range(2):
                for s in simulate_talk(user, lambda c: decide_now(mpc, c), talk=t):
                    await mpc.feedback(_feedback(s))
                await mpc.end_talk(t)

        VirtualClock().run(main())
        return mpc.user_model.predict_proba(ds.model_inputs()[:100])

    assert np.array_equal(once(), once())


def test_retraining_does_not_freeze_the_event_loop(base: Any) -> None:
    _, ds = base
    big = train_model(ds, "lgbm", {"n_estimators": 150}, test_size=None).model
    mpc = MPCDecision(model=big, adapt=True, base_dataset=ds, adapt_options={"base_samples": 1500},
                      clock=WallClock())
    user = create_user("talkative", 5, seed=5)
    ticks = 0

    async def ticker() -> None:
        nonlocal ticks
        while True:
            await asyncio.sleep(0.005)
            ticks += 1

    async def main() -> float:
        await mpc.setup()
        for s in simulate_talk(user, lambda c: decide_now(mpc, c), talk=0):
            await mpc.feedback(_feedback(s))
        task = asyncio.create_task(ticker())
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await mpc.end_talk(0)  # retrains in a worker thread
        elapsed = loop.time() - t0
        task.cancel()
        return elapsed

    elapsed = WallClock().run(main())
    assert mpc.user_model is not big
    assert ticks >= max(3, int(elapsed / 0.005 * 0.2)), (ticks, elapsed)


def test_bad_adaptation_options(base: Any) -> None:
    model, ds = base
    with pytest.raises(ConfigError, match="unknown adaptation strategy"):
        MPCDecision(model=model, adapt=True, adapt_strategy="magic").prepare()
    with pytest.raises(ConfigError, match="unknown adaptation option"):
        MPCDecision(model=model, adapt=True, adapt_options={"base_size": 3}).prepare()

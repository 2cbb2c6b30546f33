"""Online adaptation between talks: strategies, determinism, off-loop retraining, and that it
raises the reward for simulated individuals who differ from the base persona."""

from __future__ import annotations

import asyncio
import copy
from typing import Any

import numpy as np
import pytest

from framework.core.clock import VirtualClock, WallClock
from framework.core.errors import AdaptationError, ConfigError
from framework.decision.module import DecisionContext, Feedback, decide_now
from framework.decision.mpc import MPCDecision
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.features import candidate_matrix, state_vector
from framework.interaction.observation import RoundObservation
from framework.learning.adaptation import (
    AdaptationConfig,
    Adapter,
    OptimisticModel,
    VotingEnsemble,
    changes_state,
)
from framework.learning.training import train_model
from framework.learning.user_models import LightGBMModel, UserModel
from simulator.batch.talk import simulate_talk
from simulator.user.persona_user import create_user
from tests.support.model_data import small_dataset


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


#: The first ten individuals of the talkative persona (each flips 1-2 preferences; see
#: Persona.sample_individual), not picked by their results
INDIVIDUALS = tuple(range(10))
TALKS = 16
EDGE = 5  # talks compared at the start and at the end


def _standard_error(x: np.ndarray) -> float:
    return float(np.std(x, ddof=1) / np.sqrt(len(x)))


def test_adaptation_raises_the_reward_for_individuals(base: Any) -> None:
    """The paper's Fig. 7 in small: the same people, the same talk seeds, with and without
    adaptation (exploring, the default). The reward rises over the talks and ends clearly above
    the non-adapting MPC's; margins are twice the standard error across individuals and at
    least 0.05 per decision (the size of the whole old effect)."""
    model, ds = base
    adapted, fixed = [], []
    for individual in INDIVIDUALS:
        adapted.append(
            _run(
                MPCDecision(model=model, adapt=True, base_dataset=ds, adapt_options={"base_samples": 500}),
                individual,
                TALKS,
            )
        )
        fixed.append(_run(MPCDecision(model=model), individual, TALKS))
    a, f = np.array(adapted), np.array(fixed)
    assert a[:, 0] == pytest.approx(f[:, 0])  # identical before the first adaptation
    first, last, last_fixed = a[:, :EDGE].mean(axis=1), a[:, -EDGE:].mean(axis=1), f[:, -EDGE:].mean(axis=1)
    rise, lead = last - first, last - last_fixed  # per individual (paired)
    assert rise.mean() > max(0.05, 2 * _standard_error(rise)), (a.mean(axis=0), rise)
    assert lead.mean() > max(0.05, 2 * _standard_error(lead)), (a.mean(axis=0), f.mean(axis=0), lead)
    assert (lead > 0).sum() >= len(INDIVIDUALS) - 1, lead  # not one lucky person


def test_exploration_tries_what_the_persona_model_advises_against(base: Any) -> None:
    """Why adaptation explores: the persona's model rates calm gestures badly, so a greedy robot
    rarely tries them and cannot learn that individual 33 (vivid -> calm) likes them. With the
    default exploration the robot tries more of the actions it has not seen this person react
    to, calm gestures among them, within the first three talks."""
    model, ds = base
    assert create_user("talkative", 33).profile.deviations == ("gesture: vivid -> calm",)

    def tried(exploration: float) -> set[str]:
        mpc = MPCDecision(
            model=model,
            adapt=True,
            base_dataset=ds,
            adapt_options={"base_samples": 300, "exploration": exploration},
        )
        user = create_user("talkative", 33, seed=33)
        actions: set[str] = set()
        for t in range(3):
            samples = simulate_talk(user, lambda c: decide_now(mpc, c), talk=t)
            actions |= {s.action for s in samples if s.robot_before.apply(s.action) != s.robot_before}
            for s in samples:
                mpc.apply_user_feedback(_feedback(s))
            mpc.adapt_now(t)
        return actions

    greedy, exploring = tried(0.0), tried(0.5)
    assert "gesture_calm" in exploring and len(exploring) >= len(greedy) + 2, (greedy, exploring)


def test_optimism_fades_with_tries_and_skips_actions_that_change_nothing(base: Any) -> None:
    model, ds = base
    adapter = Adapter(model, ds, AdaptationConfig(base_samples=50, exploration=0.5), seed=0)
    state = state_vector(RoundObservation(), ExpressiveState(volume="high"))
    X = candidate_matrix(state, ADAPTIVE_ACTIONS)
    adapter.add(X[:1], ["neutral"])
    opt = adapter.adapt(0)
    assert isinstance(opt, OptimisticModel) and opt.model is adapter.current
    b0 = opt.bonus(X)
    i = ADAPTIVE_ACTIONS.index
    assert b0[i("louder")] == 0 and b0[i("nothing")] == 0  # at high volume louder changes nothing
    assert b0[i("quieter")] == pytest.approx(0.5)
    assert np.allclose(opt.predict_proba(X).sum(axis=1), 1.0)
    assert (opt.predict_proba(X)[:, 2] >= adapter.current.predict_proba(X)[:, 2] - 1e-12).all()
    adapter.add(X[[i("quieter")] * 3], ["bad"] * 3)  # counted live, during the talk
    assert opt.bonus(X)[i("quieter")] == pytest.approx(0.5 / 2)
    plain = Adapter(model, ds, AdaptationConfig(base_samples=50, exploration=0.0), seed=0)
    plain.add(X[:1], ["neutral"])
    assert not isinstance(plain.adapt(0), OptimisticModel)


def test_changes_state_agrees_with_the_robot() -> None:
    import itertools

    from framework.interaction.expressive_state import GESTURE_STYLES, LEVELS

    for v, r, p, g, m, z in itertools.product(LEVELS, LEVELS, LEVELS, GESTURE_STYLES, (0, 1), (0, 1)):
        robot = ExpressiveState(
            volume=v, speech_rate=r, pitch=p, gesture_style=g, movements=bool(m), gaze=bool(z)
        )
        _, changes = changes_state(
            candidate_matrix(state_vector(RoundObservation(), robot), ADAPTIVE_ACTIONS)
        )
        assert changes.tolist() == [robot.apply(a) != robot for a in ADAPTIVE_ACTIONS]


@pytest.mark.parametrize("strategy", ["retrain", "ensemble", "continue", "refit"])
def test_strategies_build_a_working_model(strategy: str, base: Any) -> None:
    model, ds = base
    mpc = MPCDecision(
        model=model,
        adapt=True,
        base_dataset=ds,
        adapt_strategy=strategy,
        adapt_options={"base_samples": 300, "continue_rounds": 5},
    )
    _run(mpc, 3, 2)
    optimistic = mpc.user_model
    assert isinstance(optimistic, OptimisticModel)  # exploring by default; the learned model inside
    adapted = optimistic.model
    assert adapted is not None and adapted is not model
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
        mpc = MPCDecision(
            model=model,
            adapt=True,
            base_dataset=ds,
            adapt_options={"base_samples": 300},
            clock=VirtualClock(),
        )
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
    mpc = MPCDecision(
        model=big, adapt=True, base_dataset=ds, adapt_options={"base_samples": 1500}, clock=WallClock()
    )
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


def test_a_failing_retraining_is_one_line(base: Any) -> None:
    """Before: LightGBM's two-line 'Check failed: (bagging_fraction) <= (1.0)' as an internal
    error (a parameter the model-file checks now refuse; here set in memory)."""
    model, ds = base
    broken = copy.deepcopy(model)
    broken.subsample = 5.0
    adapter = Adapter(broken, ds, AdaptationConfig(base_samples=20), seed=0)
    adapter.add(ds.model_inputs()[:12], ds.y[:12])
    with pytest.raises(AdaptationError) as info:
        adapter.adapt(0)
    msg = str(info.value)
    assert msg.startswith("adapting lgbm after talk 0 failed: LightGBMError: "), msg
    assert "bagging_fraction" in msg and "\n" not in msg

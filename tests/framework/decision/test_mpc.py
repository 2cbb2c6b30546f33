"""The MPC decision module: Algorithm 1, cost functions, horizons (beam vs exhaustive), Eq. 1, and
the multi-step ``levels`` objective (no positive cycles, never worse where greedy is optimal,
dynamic programming equal to enumeration, horizon clipped at the end of a talk)."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from framework.core.errors import ConfigError
from framework.decision.module import DECISION_MODULES, DecisionContext, Feedback, decide_now
from framework.decision.mpc import MPCDecision, QualityCost, plan
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.features import LABELS, candidate_matrix
from framework.interaction.observation import RoundObservation
from framework.interaction.reward import PAPER_ALPHA, PAPER_BETA, PAPER_REWARD, RewardFunction
from framework.learning.training import train_model
from framework.learning.transition_model import TransitionModel
from framework.learning.user_models import UserModel, make_user_model, save_model
from tests.support.model_data import small_dataset


class Counting(UserModel):
    """Wraps a fitted model and counts predict_proba calls and rows."""

    name = "test_counting"

    def __init__(self, inner: Any = None) -> None:
        self.inner = inner

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        raise NotImplementedError

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        self.calls += 1
        self.rows += X.shape[0]
        return np.asarray(self.inner.predict_proba(X))

    @classmethod
    def of(cls, inner: UserModel) -> Counting:
        c = cls(inner)
        c.classes_, c.n_features_in_ = inner.classes_, inner.n_features_in_
        c.calls = c.rows = 0
        return c


@pytest.fixture(scope="module")
def trained() -> tuple[UserModel, TransitionModel, Any]:
    ds = small_dataset(150)
    res = train_model(ds, "lgbm", {"n_estimators": 30}, seed=0)
    return res.model, TransitionModel().fit(ds), ds


def _contexts(ds: Any, n: int) -> list[DecisionContext]:
    """Real decision contexts: the before-states of dataset rows."""
    out = []
    for i in np.linspace(0, len(ds) - 1, n).astype(int):
        row = ds.X[i]
        obs = RoundObservation(
            time_from_last_question=row[0],
            number_of_question_asked=int(row[1]),
            time_from_last_event=row[2],
            silence_detected=int(row[3]),
            user_speech_time=row[4],
            emotions={
                e: row[5 + j]
                for j, e in enumerate(("angry", "disgust", "fear", "happy", "sad", "surprise", "neutral"))
            },
            gaze={
                g: row[12 + j] for j, g in enumerate(("contact", "down", "up", "left", "right", "diagonal"))
            },
        )
        robot = ExpressiveState(volume=("low", "normal", "high")[i % 3], gaze=bool(i % 2))
        out.append(DecisionContext(obs, robot, round=int(i % 12)))
    return out


def test_h1_picks_the_argmax_in_one_batched_call(trained: Any) -> None:
    model, _, ds = trained
    counting = Counting.of(model)
    mpc = MPCDecision(model=counting, horizon=1)
    for ctx in _contexts(ds, 20):
        counting.calls = counting.rows = 0
        d = decide_now(mpc, ctx)
        assert counting.calls == 1 and counting.rows == len(ADAPTIVE_ACTIONS)
        proba = model.predict_proba(candidate_matrix(ctx.state))
        expected = proba @ np.array([-1.0, 0.0, 1.0])
        assert d.action == ADAPTIVE_ACTIONS[int(np.argmax(expected))]
        assert set(d.scores) == set(ADAPTIVE_ACTIONS) == set(d.predicted)
        assert np.allclose([d.scores[a] for a in ADAPTIVE_ACTIONS], expected, atol=1e-6)
        assert np.allclose(
            [[d.predicted[a][lab] for lab in LABELS] for a in ADAPTIVE_ACTIONS], proba, atol=1e-6
        )
        assert d.plan == ()


def test_candidate_subsets_and_other_costs(trained: Any) -> None:
    model, tm, ds = trained
    ctx = _contexts(ds, 1)[0]
    sub = DecisionContext(ctx.observation, ctx.robot_state, candidates=("louder", "quieter", "slower"))
    d = decide_now(MPCDecision(model=model, cost="p_good"), sub)
    proba = model.predict_proba(candidate_matrix(sub.state, sub.candidates))
    assert d.action == sub.candidates[int(np.argmax(proba[:, 2]))]
    d = decide_now(MPCDecision(model=model, cost="reward", transition=tm), ctx)
    assert d.action in ADAPTIVE_ACTIONS and len(d.scores) == 14
    custom = decide_now(MPCDecision(model=model, cost=lambda p, s, n, r: -p[:, 0]), ctx)  # least bad
    bad = model.predict_proba(candidate_matrix(ctx.state))[:, 0]
    assert custom.action == ADAPTIVE_ACTIONS[int(np.argmin(bad))]


def _brute_force(
    model: UserModel,
    tm: TransitionModel,
    state: np.ndarray,
    cands: tuple[str, ...],
    horizon: int,
    discount: float,
) -> tuple[tuple[str, ...], float]:
    """Independent reference: every sequence scored on its own, one row at a time."""
    cost = QualityCost()
    best: tuple[tuple[str, ...], float] | None = None
    for seq in itertools.product(cands, repeat=horizon):
        s, value = state.reshape(1, -1), 0.0
        for d, a in enumerate(seq):
            ai = np.array([ADAPTIVE_ACTIONS.index(a)])
            p = model.predict_proba(np.hstack([s, ai[:, None].astype(float)]))
            value += discount**d * float(cost(p, s, None, None)[0])  # type: ignore[arg-type]
            s = tm.predict(s, ai)
        if best is None or value > best[1] + 1e-12:
            best = (seq, value)
    assert best is not None
    return best


@pytest.mark.parametrize("horizon", [2, 3])
def test_beam_search_agrees_with_exhaustive_search(trained: Any, horizon: int) -> None:
    model, tm, ds = trained
    cands = ("nothing", "louder", "quieter", "gesture_vivid")
    for ctx in _contexts(ds, 6):
        ref_seq, ref_value = _brute_force(model, tm, ctx.state, cands, horizon, 0.9)
        exhaustive = plan(model, ctx.state, cands, horizon=horizon, transition=tm, beam_width=None)
        covering = plan(
            model, ctx.state, cands, horizon=horizon, transition=tm, beam_width=len(cands) ** (horizon - 1)
        )
        for p in (exhaustive, covering):
            assert tuple(ADAPTIVE_ACTIONS[i] for i in p.sequence) == ref_seq
            assert p.value == pytest.approx(ref_value, abs=1e-9)
        assert exhaustive.model_calls == horizon  # one batched call per depth


def test_default_beam_is_batched_and_near_exhaustive(trained: Any) -> None:
    model, tm, ds = trained
    counting = Counting.of(model)
    mpc = MPCDecision(model=counting, horizon=3, transition=tm, beam_width=14, objective="labels")
    agree, regret = 0, []
    contexts = _contexts(ds, 10)
    for ctx in contexts:
        counting.calls = counting.rows = 0
        d = decide_now(mpc, ctx)
        assert counting.calls == 3 and counting.rows == 14 + 14 * 14 * 2  # vs 3,010 exhaustive
        assert len(d.plan) == 3 and d.plan[0] == d.action
        full = plan(model, ctx.state, ADAPTIVE_ACTIONS, horizon=3, transition=tm, beam_width=None)
        agree += ADAPTIVE_ACTIONS[full.sequence[0]] == d.action
        regret.append(full.value - max(d.scores.values()))
    assert agree >= 0.8 * len(contexts)
    assert float(np.mean(regret)) < 0.05


def test_eq1_by_hand() -> None:
    before = RoundObservation(emotions={"neutral": 1.0}, gaze={"contact": 1.0})
    after = RoundObservation(emotions={"happy": 0.5, "neutral": 0.5}, gaze={"contact": 0.5, "down": 0.5})
    # Q_E = 5.5 * 0.5 + 4.0 * (0.5 - 1) = 0.75 ; Q_G = 4.0 * (0.5 - 1) - 1.0 * 0.5 = -2.5
    assert PAPER_REWARD(before, after) == pytest.approx(-1.75)
    # per-user coefficients: this person's happiness counts double, gaze down not at all
    personal = RewardFunction(alpha={**PAPER_ALPHA, "happy": 11.0}, beta={**PAPER_BETA, "down": 0.0})
    assert personal(before, after) == pytest.approx(11 * 0.5 - 2.0 - 2.0)
    sad = RoundObservation(emotions={"sad": 0.6, "angry": 0.4}, gaze={"right": 1.0})
    expected = (-2.5 * 0.6 - 6.75 * 0.4 - 4.0) + (-3.625 - 4.0)
    assert PAPER_REWARD(before, sad) == pytest.approx(expected)


def test_the_reward_is_computed_once_by_the_episode_and_the_mpc_learns_from_it() -> None:
    """The MPC keeps the feedback's reward (the run's Eq. 1, computed once by the episode), even
    when it plans with other coefficients: what it learns from is what the transcript shows."""
    from framework.decision.episode import Episode
    from framework.decision.module import Decision

    before = RoundObservation(emotions={"neutral": 1.0}, gaze={"contact": 1.0})
    after = RoundObservation(emotions={"happy": 0.5, "neutral": 0.5}, gaze={"contact": 0.5, "down": 0.5})
    episode = Episode()
    episode.observed(before)
    episode.decided(episode.context(ExpressiveState()), Decision(action="louder"))
    (record,) = episode.observed(after)
    assert record.feedback is not None and record.feedback.reward == pytest.approx(-1.75)
    model = make_user_model("one_rule").fit(np.zeros((3, 38)), ["good", "bad", "neutral"])
    planning_with_other_weights = MPCDecision(model=model, reward={"alpha": {"happy": 11.0}})
    assert planning_with_other_weights.apply_user_feedback(record.feedback) == pytest.approx(-1.75)


def test_decide_never_suspends_and_registry_kwargs(trained: Any, tmp_path: Any) -> None:
    model, _, ds = trained
    path = save_model(model, tmp_path / "m.hrimodel", {"transition": TransitionModel().fit(ds).to_dict()})
    factory = DECISION_MODULES.get("mpc")
    mpc = factory(
        seed=1, bus=None, clock=None, person="p1", model=path, horizon=2, adapt=False, objective="labels"
    )
    ctx = _contexts(ds, 1)[0]
    coro = mpc.decide(ctx)
    with pytest.raises(StopIteration) as stop:
        coro.send(None)  # completes without ever yielding to an event loop
    assert stop.value.value.action in ADAPTIVE_ACTIONS
    assert len(stop.value.value.plan) == 2  # the transition model came from the model file


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"horizon": 0}, "option 'horizon' must be at least 1 (got 0)"),
        ({"horizon": True}, "option 'horizon' must be an integer (got True)"),
        ({"discount": 1.5}, "option 'discount' must be in (0, 1] (got 1.5)"),
        (
            {"beam_width": 0},
            "option 'beam_width' must be an integer of at least 1, or None to search exhaustively (got 0)",
        ),
        ({"compiled": "x"}, "option 'compiled' must be one of auto, always, never (got 'x')"),
        ({"change_cost": -0.1}, "option 'change_cost' must be a number >= 0 (got -0.1)"),
        ({"reward": {"gamma": {}}}, "option 'reward': unknown keys ['gamma'] (expected alpha, beta)"),
        ({"cost": "fun"}, "unknown MPC cost function 'fun' (available: p_good, quality, reward)"),
        (
            {"cost_options": {"label_valeus": {"good": 2}}},
            "MPC cost function 'quality' does not take option 'label_valeus'; did you mean 'label_values'? "
            "(it takes: label_values)",
        ),
        (
            {"cost_options": {"label_values": {"great": 2}}},
            "MPC cost function 'quality': option 'label_values' has unknown labels ['great'] "
            "(the labels: bad, neutral, good)",
        ),
        (
            {"cost": "p_good", "cost_options": {"label": "great"}},
            "MPC cost function 'p_good': option 'label' must be one of bad, neutral, good (got 'great')",
        ),
    ],
)
def test_every_option_is_checked_once_when_the_module_is_built(options: dict[str, Any], message: str) -> None:
    """No model is needed: the registry builds the module (and its cost function, with the
    binder) and a bad option is one line in the binder's style, before anything is loaded."""
    with pytest.raises(ConfigError) as info:
        DECISION_MODULES.build("mpc", options)
    assert str(info.value) == f"decision module 'mpc': {message}"


def test_cost_options_reach_the_cost_function(trained: Any) -> None:
    model, _, ds = trained
    ctx = _contexts(ds, 1)[0]
    proba = model.predict_proba(candidate_matrix(ctx.state))
    d = decide_now(
        MPCDecision(model=model, cost_options={"label_values": {"bad": 0, "good": 0, "neutral": 1}}), ctx
    )
    assert d.action == ADAPTIVE_ACTIONS[int(np.argmax(proba[:, LABELS.index("neutral")]))]
    d = decide_now(MPCDecision(model=model, cost="p_good", cost_options={"label": "bad"}), ctx)
    assert d.action == ADAPTIVE_ACTIONS[int(np.argmax(proba[:, LABELS.index("bad")]))]


def test_configuration_errors(trained: Any) -> None:
    model, _, ds = trained
    ctx = _contexts(ds, 1)[0]
    with pytest.raises(ConfigError, match="horizon"):
        decide_now(MPCDecision(model=model, horizon=0), ctx)
    with pytest.raises(ConfigError, match="transition model"):
        decide_now(MPCDecision(model=model, horizon=2, objective="labels"), ctx)
    with pytest.raises(ConfigError, match="unknown MPC cost"):
        decide_now(MPCDecision(model=model, cost="fun"), ctx)
    with pytest.raises(ConfigError, match="not fitted"):
        decide_now(MPCDecision(model=make_user_model("dt")), ctx)


# --------------------------------------------------------------------------- the levels objective
from framework.decision.mpc import plan_levels, plan_levels_exhaustive, plan_value  # noqa: E402
from framework.interaction.features import decode_robot  # noqa: E402
from framework.learning.transition_model import (  # noqa: E402
    N_ROBOT_STATES,
    LevelModel,
    robot_levels,
    robot_space,
)

SPACE = robot_space("human")
PREFERRED = ExpressiveState(volume="normal", speech_rate="high", gesture_style="vivid")


def _comfort(robot: ExpressiveState, pref: ExpressiveState = PREFERRED) -> float:
    """A hand-made additive comfort: minus the ordinal distance to ``pref`` (greedy is optimal)."""
    a, b = robot_levels(robot), robot_levels(pref)
    return -float(sum(abs(x - y) for x, y in zip(a, b, strict=True)))


def _table(fn: Any = _comfort) -> np.ndarray:
    """(324, 2) levels from a comfort function (the same whether the state just changed or not)."""
    v = np.array([fn(s) for s in SPACE.states])
    return np.stack([v, v], axis=1)


class ChangeJudge(UserModel):
    """A hand-made classifier that judges the *change* of comfort, like the expert system: moving
    towards the preference is good, moving away only neutral, doing nothing neutral."""

    name = "test_change_judge"

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        raise NotImplementedError

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        out = np.zeros((len(X), 3))
        for i, row in enumerate(X):
            before = decode_robot(row[:37])
            after = before.apply(ADAPTIVE_ACTIONS[int(row[37])])
            out[i, 2 if _comfort(after) > _comfort(before) else 1] = 1.0
        return out

    @classmethod
    def fitted(cls) -> ChangeJudge:
        m = cls()
        m.classes_, m.n_features_in_ = np.array(LABELS), 38
        return m


def _state_at(robot: ExpressiveState) -> np.ndarray:
    from framework.interaction.features import state_vector

    return state_vector(RoundObservation(), robot)


def test_labels_objective_has_positive_cycles_levels_objective_has_none() -> None:
    """At the preferred state the label objective values an away-and-back detour above staying
    (even with the user part held, i.e. without any prediction error); the level objective
    never: a cycle earns the levels it visits."""
    judge = ChangeJudge.fitted()
    at_pref = _state_at(PREFERRED)
    labels = plan(judge, at_pref, ADAPTIVE_ACTIONS, horizon=2, hold_user=True, beam_width=None)
    stay = 2 * 0.0  # "nothing" twice is neutral twice
    assert labels.value > stay + 0.5  # e.g. gesture_normal (neutral) then gesture_vivid (good)
    first, second = (ADAPTIVE_ACTIONS[i] for i in labels.sequence)
    assert PREFERRED.apply(first) != PREFERRED and PREFERRED.apply(first).apply(second) == PREFERRED
    table = _table()
    start = SPACE.index(PREFERRED)
    for h in (2, 3):
        for left in (h, 12):
            p = plan_levels(table, SPACE, start, ADAPTIVE_ACTIONS, horizon=h, rounds_left=left)
            assert all(SPACE.states[start].apply(ADAPTIVE_ACTIONS[i]) == PREFERRED for i in p.sequence)
    # any learned table, even one that pays for changing: from the best state, every plan stays
    rng = np.random.default_rng(0)
    for _ in range(20):
        noisy = rng.normal(size=(N_ROBOT_STATES, 2))
        noisy[:, 1] += 3.0  # a (wrongly) learned bonus for changing
        best = int(np.argmax(noisy[:, 0]))
        for h in (2, 3):
            p = plan_levels(noisy, SPACE, best, ADAPTIVE_ACTIONS, horizon=h, rounds_left=12, change_cost=0.0)
            assert all(SPACE.next[best, i] == best for i in p.sequence)
    # every 2-cycle from every state is worth no more than staying where it started
    for start in rng.choice(N_ROBOT_STATES, 30, replace=False):
        s0 = SPACE.states[start]
        for a, b in itertools.product(ADAPTIVE_ACTIONS, repeat=2):
            if s0.apply(a).apply(b) != s0 or s0.apply(a) == s0:
                continue
            cycle = plan_value(table, SPACE, int(start), (a, b), rounds_left=2, change_cost=0.0)
            still = plan_value(
                table, SPACE, int(start), ("nothing", "nothing"), rounds_left=2, change_cost=0.0
            )
            assert cycle <= still + 1e-12 or table[SPACE.index(s0.apply(a)), 1] > table[start, 0]


def _closed_loop(table: np.ndarray, start: ExpressiveState, horizon: int, rounds: int) -> float:
    """Receding horizon on the hand-made table: the realised sum of levels over a talk."""
    s, total = SPACE.index(start), 0.0
    for r in range(rounds):
        p = plan_levels(table, SPACE, s, ADAPTIVE_ACTIONS, horizon=horizon, rounds_left=rounds - r)
        a = p.sequence[0]
        s = int(SPACE.next[s, a])
        total += float(table[s, 0])
    return total


def test_longer_horizons_never_worse_where_greedy_is_optimal() -> None:
    """Additive comfort (greedy optimal): H=2 and H=3 earn exactly what H=1 earns, from many
    starts, and what the paper's greedy label choice earns on the matching change judge."""
    table = _table()
    judge = ChangeJudge.fitted()
    rng = np.random.default_rng(1)
    for start in rng.choice(N_ROBOT_STATES, 25, replace=False):
        s0 = SPACE.states[start]
        base = _closed_loop(table, s0, 1, 12)
        for h in (2, 3):
            assert _closed_loop(table, s0, h, 12) >= base - 1e-9
        s, paper = s0, 0.0  # the paper's H=1 on the change judge
        for _ in range(12):
            d = plan(judge, _state_at(s), ADAPTIVE_ACTIONS, horizon=1)
            s = s.apply(ADAPTIVE_ACTIONS[d.sequence[0]])
            paper += _comfort(s)
        assert base >= paper - 1e-9


def _xor_table(alone: float = -0.5) -> np.ndarray:
    """Vivid gestures liked only with fast speech, each alone disliked: greedy stays put."""

    def comfort(s: ExpressiveState) -> float:
        vivid, fast = s.gesture_style == "vivid", s.speech_rate == "high"
        return 1.0 if vivid and fast else alone if vivid or fast else 0.0

    return _table(comfort)


def test_look_ahead_finds_what_greedy_cannot() -> None:
    table = _xor_table()
    start = ExpressiveState()
    assert _closed_loop(table, start, 1, 12) == pytest.approx(0.0)
    assert _closed_loop(table, start, 2, 12) == pytest.approx(-0.5 + 11 * 1.0)  # one round through
    # ... but not at the end of a talk: with 2 rounds left a detour through -1 does not pay
    s = SPACE.index(start)
    p = plan_levels(_xor_table(-1.0), SPACE, s, ADAPTIVE_ACTIONS, horizon=3, rounds_left=2)
    assert [ADAPTIVE_ACTIONS[i] for i in p.sequence] == ["nothing", "nothing"]


@pytest.mark.parametrize("horizon", [1, 2, 3])
def test_dynamic_programming_equals_exhaustive_enumeration(horizon: int) -> None:
    rng = np.random.default_rng(horizon)
    for trial in range(8):
        table = rng.normal(size=(N_ROBOT_STATES, 2))
        start = int(rng.integers(N_ROBOT_STATES))
        cands = ADAPTIVE_ACTIONS if trial % 2 else tuple(rng.choice(ADAPTIVE_ACTIONS, 6, replace=False))
        left = (None, 1, 2, 5, 12)[trial % 5]
        kw = {
            "horizon": horizon,
            "rounds_left": left,
            "discount": (0.9, 1.0)[trial % 2],
            "change_cost": (0.0, 0.05)[trial % 2],
        }
        dp = plan_levels(table, SPACE, start, cands, **kw)
        ex = plan_levels_exhaustive(table, SPACE, start, cands, **kw)
        assert dp.sequence == ex.sequence
        assert dp.value == pytest.approx(ex.value, abs=1e-9)
        assert np.allclose(dp.first_scores, ex.first_scores)
        assert plan_value(
            table,
            SPACE,
            start,
            [ADAPTIVE_ACTIONS[i] for i in dp.sequence],
            rounds_left=left,
            discount=kw["discount"],
            change_cost=kw["change_cost"],
        ) == pytest.approx(dp.value)


def test_horizon_is_clipped_to_the_rounds_left() -> None:
    table = _xor_table()
    s = SPACE.index(ExpressiveState(gesture_style="vivid"))
    one = plan_levels(table, SPACE, s, ADAPTIVE_ACTIONS, horizon=3, rounds_left=1)
    assert len(one.sequence) == 1 and ADAPTIVE_ACTIONS[one.sequence[0]] == "faster"
    assert one.value == pytest.approx(1.0 - 0.01)  # the last step only, no terminal value
    assert len(plan_levels(table, SPACE, s, ADAPTIVE_ACTIONS, horizon=3, rounds_left=2).sequence) == 2
    assert len(plan_levels(table, SPACE, s, ADAPTIVE_ACTIONS, horizon=3, rounds_left=None).sequence) == 3
    with pytest.raises(ConfigError, match="rounds_left"):
        plan_levels(table, SPACE, s, ADAPTIVE_ACTIONS, horizon=3, rounds_left=0)


def test_change_cost_breaks_ties_towards_fewer_changes() -> None:
    flat = np.zeros((N_ROBOT_STATES, 2))
    p = plan_levels(flat, SPACE, 0, tuple(reversed(ADAPTIVE_ACTIONS)), horizon=3, rounds_left=12)
    assert all(SPACE.next[0, i] == 0 for i in p.sequence)  # no change when nothing is gained


def test_mpc_levels_module(trained: Any) -> None:
    model, _, ds = trained
    counting = Counting.of(model)
    level = LevelModel().fit(ds)
    mpc = MPCDecision(model=counting, horizon=3, level_model=level)  # objective auto -> levels
    for ctx in _contexts(ds, 5):
        counting.calls = counting.rows = 0
        ctx12 = DecisionContext(ctx.observation, ctx.robot_state, round=ctx.round, rounds_left=2)
        d = decide_now(mpc, ctx12)
        # the classifier is called once, on the observed state only (for the transcript)
        assert counting.calls == 1 and counting.rows == len(ADAPTIVE_ACTIONS)
        assert len(d.plan) == 2 and d.plan[0] == d.action and "levels" in d.reason
        space = robot_space(ctx.robot_state.gaze_strategy)
        ref = plan_levels_exhaustive(
            mpc.level_table(ctx12),
            space,
            space.index(ctx.robot_state),
            ADAPTIVE_ACTIONS,
            horizon=3,
            rounds_left=2,
        )
        assert d.plan == tuple(ADAPTIVE_ACTIONS[i] for i in ref.sequence)
    with pytest.raises(ConfigError, match="level model"):
        decide_now(MPCDecision(model=model, horizon=2), _contexts(ds, 1)[0])
    with pytest.raises(ConfigError, match="objective"):
        decide_now(MPCDecision(model=model, objective="fun"), _contexts(ds, 1)[0])
    # talk_rounds stands in for an unknown rounds_left (round 12 of 12: one decision left)
    last = DecisionContext(ctx.observation, ctx.robot_state, round=12)
    assert (
        len(decide_now(MPCDecision(model=model, horizon=3, level_model=level, talk_rounds=12), last).plan)
        == 1
    )
    risky = MPCDecision(model=model, horizon=2, level_model=level, risk=1.0)
    assert np.all(risky.level_table(last) <= mpc.level_table(last) + 1e-12)


def test_level_model_learns_an_interaction_and_round_trips() -> None:
    """Synthetic samples whose happiness after the action is high only for vivid gestures
    together with fast speech: the pairwise crosses represent it; the table ranks it first."""
    from framework.interaction.features import N_FEATURES, sample_vector

    rng = np.random.default_rng(0)
    rows = []
    for _ in range(3000):
        robot = SPACE.states[int(rng.integers(N_ROBOT_STATES))]
        a = ADAPTIVE_ACTIONS[int(rng.integers(len(ADAPTIVE_ACTIONS)))]
        after_robot = robot.apply(a)
        liked = after_robot.gesture_style == "vivid" and after_robot.speech_rate == "high"
        happy = float(np.clip((0.7 if liked else 0.2) + rng.normal(0, 0.1), 0, 1))
        after = RoundObservation(emotions={"happy": happy, "neutral": 1 - happy})
        rows.append(sample_vector(RoundObservation(), robot, a, after))
    X = np.asarray(rows)
    assert X.shape[1] == N_FEATURES
    A, Y = LevelModel.rows_from_samples(X[:, :37], X[:, 37], X[:, 38:])
    lm = LevelModel().fit_rows(A, Y)
    w = RewardFunction().weights
    table = lm.level_table(_state_at(ExpressiveState()), w, "human")
    best = SPACE.states[int(np.argmax(table[:, 0]))]
    assert best.gesture_style == "vivid" and best.speech_rate == "high"
    again = LevelModel.from_dict(lm.to_dict())
    state = _state_at(best)
    assert np.allclose(again.level_table(state, w, "stare"), lm.level_table(state, w, "stare"))
    assert np.all(lm.sd_table(w, "human") > 0)


def test_adaptation_refits_the_level_model(trained: Any) -> None:
    model, _, ds = trained
    mpc = MPCDecision(
        model=model,
        horizon=2,
        adapt=True,
        base_dataset=ds,
        adapt_options={"base_samples": 50, "exploration": 0.0},
    )
    mpc.prepare()
    before = mpc._level
    for ctx in _contexts(ds, 12):
        d = decide_now(mpc, ctx)
        mpc.apply_user_feedback(Feedback(ctx, d.action, ctx.observation, reward=0.0, label="good"))
    mpc.adapt_now(0)
    assert mpc._level is not before and mpc._level is not None and mpc._level.coef_ is not None

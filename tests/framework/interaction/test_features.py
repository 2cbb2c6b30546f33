"""The interaction layer's data: the 51-column feature codec (encode, decode, encode again gives
the same columns), the round observation's dict form, and the reward of Eq. 1 against values
computed by hand from the paper's coefficients (SPEC section 7)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from framework.core.errors import ConfigError
from framework.core.events import EMOTIONS, GAZE_DIRECTIONS, GAZE_STRATEGIES
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, GESTURE_STYLES, LEVELS, ExpressiveState
from framework.interaction.features import (
    FEATURES,
    N_FEATURES,
    N_STATE,
    STATE_NAMES,
    after_vector,
    decode_robot,
    decode_state,
    sample_vector,
    split_sample,
    state_vector,
)
from framework.interaction.observation import TRIGGERED_EVENTS, RoundObservation
from framework.interaction.reward import PAPER_ALPHA, PAPER_BETA, PAPER_REWARD, RewardFunction

EXAMPLES = settings(max_examples=200, deadline=None)

#: The paper's coefficients, written out here from SPEC section 7 (not imported from the code).
ALPHA = {
    "angry": -6.75,
    "disgust": -5.5,
    "fear": -10.0,
    "happy": 5.5,
    "sad": -2.5,
    "surprise": 1.5,
    "neutral": 4.0,
}
BETA = {"contact": 4.0, "down": -1.0, "up": -1.75, "left": 0.5, "right": -3.625, "diagonal": -0.25}

unit = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)


def shares(names: tuple[str, ...], at_most: int) -> st.SearchStrategy[dict[str, float]]:
    """Shares of some of ``names`` (at least one, at most ``at_most``) that sum to 1."""

    @st.composite
    def build(draw: st.DrawFn) -> dict[str, float]:
        chosen = draw(st.lists(st.sampled_from(names), min_size=1, max_size=at_most, unique=True))
        weights = draw(st.lists(st.integers(1, 100), min_size=len(chosen), max_size=len(chosen)))
        return {name: w / sum(weights) for name, w in zip(chosen, weights, strict=True)}

    return build()


observations = st.builds(
    RoundObservation,
    time_from_last_question=unit,
    number_of_question_asked=st.integers(0, 20),
    time_from_last_event=unit,
    silence_detected=st.integers(0, 1),
    user_speech_time=unit,
    emotions=shares(EMOTIONS, 3),  # the top 3 emotions of a round
    gaze=shares(GAZE_DIRECTIONS, len(GAZE_DIRECTIONS)),
    triggered=st.fixed_dictionaries({e: st.integers(0, 1) for e in TRIGGERED_EVENTS}),
)
robots = st.builds(
    ExpressiveState,
    volume=st.sampled_from(LEVELS),
    speech_rate=st.sampled_from(LEVELS),
    pitch=st.sampled_from(LEVELS),
    gesture_style=st.sampled_from(GESTURE_STYLES),
    movements=st.booleans(),
    gaze=st.booleans(),
    gaze_strategy=st.sampled_from(GAZE_STRATEGIES),
)
#: Any 37 state columns within the schema's ranges (not only what an encoder writes).
raw_states = st.tuples(
    *(st.floats(min_value=f.low, max_value=f.high, allow_nan=False) for f in FEATURES if f.part == "state")
)


# ----------------------------------------------------------------------------- the feature codec


def test_the_layout_is_51_named_columns_in_their_ranges() -> None:
    assert N_FEATURES == len(FEATURES) == 51 and N_STATE == len(STATE_NAMES) == 37
    assert len({f.name for f in FEATURES}) == 51
    assert [f.part for f in FEATURES] == ["state"] * 37 + ["action"] + ["after"] * 13
    assert all(f.low <= f.high for f in FEATURES)


@EXAMPLES
@given(observations, robots)
def test_a_state_survives_encode_decode_encode(obs: RoundObservation, robot: ExpressiveState) -> None:
    encoded = state_vector(obs, robot)
    assert encoded.shape == (N_STATE,)
    obs2, robot2 = decode_state(encoded)
    assert robot2 == robot == decode_robot(encoded)
    assert (obs2.number_of_question_asked, obs2.silence_detected) == (
        obs.number_of_question_asked,
        obs.silence_detected,
    )
    assert dict(obs2.triggered) == dict(obs.triggered)
    assert np.array_equal(state_vector(obs2, robot2), encoded)


@EXAMPLES
@given(observations, robots, st.sampled_from(ADAPTIVE_ACTIONS), observations)
def test_a_sample_survives_encode_split_encode(
    before: RoundObservation, robot: ExpressiveState, action: str, after: RoundObservation
) -> None:
    encoded = sample_vector(before, robot, action, after)
    assert encoded.shape == (N_FEATURES,)
    before2, robot2, action2, after2 = split_sample(encoded)
    assert (robot2, action2) == (robot, action)
    assert np.array_equal(after_vector(after2), after_vector(after))
    assert np.array_equal(sample_vector(before2, robot2, action2, after2), encoded)


@EXAMPLES
@given(raw_states)
def test_decoding_any_state_row_is_stable_under_encode_decode(row: tuple[float, ...]) -> None:
    once = state_vector(*decode_state(np.array(row)))
    assert np.array_equal(state_vector(*decode_state(once)), once)
    lows = np.array([f.low for f in FEATURES if f.part == "state"])
    highs = np.array([f.high for f in FEATURES if f.part == "state"])
    assert np.all(once >= lows) and np.all(once <= highs)


def test_counts_and_flags_decode_rounded_half_up_and_one_hot_ties_take_the_first() -> None:
    row = state_vector(RoundObservation(), ExpressiveState())
    col = {name: i for i, name in enumerate(STATE_NAMES)}
    row[col["number_of_question_asked"]] = 2.5
    row[col["silence_detected"]] = 0.49
    row[col["triggered_events_face_lost"]] = 0.5
    for level in LEVELS:  # a tie between every volume level
        row[col[f"robot_state_volume_{level}"]] = 1.0
    obs, robot = decode_state(row)
    assert (obs.number_of_question_asked, obs.silence_detected, obs.triggered["face_lost"]) == (3, 0, 1)
    assert robot.volume == LEVELS[0]


def test_a_row_of_the_wrong_width_is_refused() -> None:
    with pytest.raises(ValueError, match="expected 37 columns, got 36"):
        decode_state(np.zeros(N_STATE - 1))
    with pytest.raises(ValueError, match="expected 51 columns, got 37"):
        split_sample(np.zeros(N_STATE))


# ----------------------------------------------------------------------------- the observation


@EXAMPLES
@given(observations)
def test_an_observation_survives_its_dict_and_json_forms(obs: RoundObservation) -> None:
    d = obs.to_dict()
    assert list(d["emotions"]) == list(EMOTIONS) and list(d["gaze"]) == list(GAZE_DIRECTIONS)
    back = RoundObservation.from_dict(json.loads(json.dumps(d)))
    assert back.to_dict() == d
    assert RoundObservation.from_dict(back.to_dict()) == back
    assert np.array_equal(back.emotion_vector(), obs.emotion_vector())
    assert np.array_equal(back.gaze_vector(), obs.gaze_vector())
    assert np.array_equal(state_vector(back, ExpressiveState()), state_vector(obs, ExpressiveState()))


def test_the_default_observation_in_dict_form() -> None:
    d = RoundObservation().to_dict()
    assert d == {
        "time_from_last_question": 1.0,
        "number_of_question_asked": 0,
        "time_from_last_event": 1.0,
        "silence_detected": 0,
        "user_speech_time": 0.0,
        "emotions": {e: 1.0 if e == "neutral" else 0.0 for e in EMOTIONS},
        "gaze": {g: 1.0 if g == "contact" else 0.0 for g in GAZE_DIRECTIONS},
        "triggered": {"question_detected": 0, "face_lost": 0},
    }
    assert RoundObservation.from_dict(d) == RoundObservation(
        emotions=d["emotions"], gaze=d["gaze"], triggered=d["triggered"]
    )


# ----------------------------------------------------------------------------- the reward (Eq. 1)


def test_the_paper_coefficients() -> None:
    assert PAPER_ALPHA == ALPHA and PAPER_BETA == BETA
    assert PAPER_REWARD.weights.tolist() == [*ALPHA.values(), *BETA.values()]


@pytest.mark.parametrize("emotion", EMOTIONS)
def test_each_emotion_alone_is_worth_its_alpha(emotion: str) -> None:
    nothing = RoundObservation(emotions={}, gaze={})
    all_of_it = RoundObservation(emotions={emotion: 1.0}, gaze={})
    assert PAPER_REWARD(nothing, all_of_it) == ALPHA[emotion]
    assert PAPER_REWARD(all_of_it, nothing) == -ALPHA[emotion]


@pytest.mark.parametrize("direction", GAZE_DIRECTIONS)
def test_each_gaze_direction_alone_is_worth_its_beta(direction: str) -> None:
    nothing = RoundObservation(emotions={}, gaze={})
    all_of_it = RoundObservation(emotions={}, gaze={direction: 1.0})
    assert PAPER_REWARD(nothing, all_of_it) == BETA[direction]


@pytest.mark.parametrize(
    ("before", "after", "q_e", "q_g"),
    [
        # neutral -> half happy; contact -> half contact, a quarter down, a quarter right:
        # Q_E = 5.5 * 0.5 + 4.0 * (0.5 - 1.0) = 0.75
        # Q_G = 4.0 * (0.5 - 1.0) - 1.0 * 0.25 - 3.625 * 0.25 = -3.15625
        (
            RoundObservation(),
            RoundObservation(
                emotions={"happy": 0.5, "neutral": 0.5}, gaze={"contact": 0.5, "down": 0.25, "right": 0.25}
            ),
            0.75,
            -3.15625,
        ),
        # angry -> fear, contact unchanged: Q_E = -10.0 - (-6.75) = -3.25, Q_G = 0
        (RoundObservation(emotions={"angry": 1.0}), RoundObservation(emotions={"fear": 1.0}), -3.25, 0.0),
        # a third each of sad, surprise, disgust -> all happy; up -> left and diagonal halves:
        # Q_E = 5.5 - (-2.5 + 1.5 - 5.5) / 3 = 5.5 + 6.5 / 3
        # Q_G = 0.5 * 0.5 - 0.25 * 0.5 - (-1.75) = 1.875
        (
            RoundObservation(emotions={"sad": 1 / 3, "surprise": 1 / 3, "disgust": 1 / 3}, gaze={"up": 1.0}),
            RoundObservation(emotions={"happy": 1.0}, gaze={"left": 0.5, "diagonal": 0.5}),
            5.5 + 6.5 / 3,
            1.875,
        ),
    ],
)
def test_the_reward_of_a_change_computed_by_hand(
    before: RoundObservation, after: RoundObservation, q_e: float, q_g: float
) -> None:
    assert PAPER_REWARD.emotion_quality(before, after) == pytest.approx(q_e, abs=1e-12)
    assert PAPER_REWARD.gaze_quality(before, after) == pytest.approx(q_g, abs=1e-12)
    assert PAPER_REWARD(before, after) == pytest.approx(q_e + q_g, abs=1e-12)
    batched = PAPER_REWARD.from_vectors(after_vector(before)[None, :], after_vector(after)[None, :])
    assert batched.shape == (1,) and batched[0] == pytest.approx(q_e + q_g, abs=1e-12)


@EXAMPLES
@given(observations, observations)
def test_the_reward_is_antisymmetric_and_zero_without_change(
    a: RoundObservation, b: RoundObservation
) -> None:
    assert PAPER_REWARD(a, a) == 0.0
    assert math.isclose(PAPER_REWARD(a, b), -PAPER_REWARD(b, a), abs_tol=1e-12)


def test_per_user_coefficients_replace_the_paper_ones_and_unknown_keys_are_refused() -> None:
    happy_only = RewardFunction(alpha={"happy": 2.0}, beta={})
    before = RoundObservation()
    after = RoundObservation(emotions={"happy": 0.25, "neutral": 0.75}, gaze={"down": 1.0})
    assert happy_only(before, after) == 0.5  # 2.0 * 0.25; every other coefficient is 0
    with pytest.raises(ConfigError, match=r"reward alpha: unknown keys \['joy'\]"):
        RewardFunction(alpha={"joy": 1.0})
    with pytest.raises(ConfigError, match=r"reward beta: unknown keys \['sideways'\]"):
        RewardFunction(beta={"sideways": 1.0})

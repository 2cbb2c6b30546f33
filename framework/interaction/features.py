"""The 51 features of a sample, defined once (SPEC section 6, the paper's Table 1).

A sample has three parts: the **state** observed before the robot's action (37 columns), the
**action** (1 column, the index into
:data:`~framework.interaction.expressive_state.ADAPTIVE_ACTIONS`), and what was observed
**after** it (13 columns: 7 emotion shares and 6 gaze shares). Plus the label (``good``,
``bad``, ``neutral``) from the expert system. Every column has a name, a group, a type and a
range; :data:`FEATURE_SCHEMA_VERSION` changes whenever the layout does, and model files record
it.

:func:`state_vector` and :func:`sample_vector` lay observations
(:class:`~framework.interaction.observation.RoundObservation`) and the robot's state out as
columns; :func:`split_sample` reads them back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from framework.core.events import (
    EMOTIONS,
    GAZE_DIRECTIONS,
    GAZE_STRATEGIES,
)
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, GESTURE_STYLES, LEVELS, ExpressiveState
from framework.interaction.observation import MAX_SPEECH_S, TRIGGERED_EVENTS, RoundObservation

FEATURE_SCHEMA_VERSION = "1.0"
LABELS: tuple[str, ...] = ("bad", "neutral", "good")


Part = Literal["state", "action", "after"]


@dataclass(frozen=True)
class Feature:
    name: str
    group: str
    part: Part
    dtype: Literal["float", "int", "binary", "category"]
    low: float
    high: float
    description: str = ""


def _build() -> tuple[Feature, ...]:
    f: list[Feature] = [
        Feature(
            "time_from_last_question",
            "time_from_last_question",
            "state",
            "float",
            0,
            1,
            "time since the user's last question in the round, scaled to the round; 1 if none",
        ),
        Feature(
            "number_of_question_asked",
            "number_of_question_asked",
            "state",
            "int",
            0,
            20,
            "questions the user asked in the round",
        ),
        Feature(
            "time_from_last_event",
            "time_from_last_event",
            "state",
            "float",
            0,
            1,
            "time since the last user event in the round, scaled to the round",
        ),
        Feature(
            "silence_detected",
            "silence_detected",
            "state",
            "binary",
            0,
            1,
            "the user fell silent long enough to end the round",
        ),
        Feature(
            "user_speech_time",
            "user_speech_time",
            "state",
            "float",
            0,
            1,
            f"seconds the user spoke, divided by {MAX_SPEECH_S:g} and capped at 1",
        ),
    ]
    f += [
        Feature(
            f"emotion_{e}",
            "emotion",
            "state",
            "float",
            0,
            1,
            f"share of {e} among the top 3 emotions observed",
        )
        for e in EMOTIONS
    ]
    f += [
        Feature(
            f"gaze_looking_on_{g}",
            "gaze_looking_on",
            "state",
            "float",
            0,
            1,
            f"share of gaze samples towards {g}",
        )
        for g in GAZE_DIRECTIONS
    ]
    f += [
        Feature(
            f"robot_gaze_strategy_{s}",
            "robot_gaze_strategy",
            "state",
            "binary",
            0,
            1,
            f"robot gaze strategy is {s}",
        )
        for s in GAZE_STRATEGIES
    ]
    for attr in ("volume", "speech_rate", "pitch"):
        f += [
            Feature(
                f"robot_state_{attr}_{lv}",
                "robot_state",
                "state",
                "binary",
                0,
                1,
                f"robot {attr} level is {lv}",
            )
            for lv in LEVELS
        ]
    f += [
        Feature(
            f"robot_state_gesture_{g}", "robot_state", "state", "binary", 0, 1, f"robot gesture style is {g}"
        )
        for g in GESTURE_STYLES
    ]
    f += [
        Feature(
            "robot_state_movements_on", "robot_state", "state", "binary", 0, 1, "robot body movements are on"
        ),
        Feature("robot_state_gaze_on", "robot_state", "state", "binary", 0, 1, "robot gaze behaviour is on"),
    ]
    f += [
        Feature(
            f"triggered_events_{e}",
            "triggered_events",
            "state",
            "binary",
            0,
            1,
            f"event {e} happened in the round",
        )
        for e in TRIGGERED_EVENTS
    ]
    f.append(
        Feature(
            "action",
            "action",
            "action",
            "category",
            0,
            len(ADAPTIVE_ACTIONS) - 1,
            "index of the robot's adaptive action in ADAPTIVE_ACTIONS",
        )
    )
    f += [
        Feature(
            f"after_emotion_{e}", "after_emotion", "after", "float", 0, 1, f"share of {e} after the action"
        )
        for e in EMOTIONS
    ]
    f += [
        Feature(
            f"after_gaze_looking_on_{g}",
            "after_gaze_looking_on",
            "after",
            "float",
            0,
            1,
            f"share of gaze towards {g} after the action",
        )
        for g in GAZE_DIRECTIONS
    ]
    return tuple(f)


FEATURES: tuple[Feature, ...] = _build()
FEATURE_NAMES: tuple[str, ...] = tuple(x.name for x in FEATURES)
STATE_NAMES: tuple[str, ...] = tuple(x.name for x in FEATURES if x.part == "state")
AFTER_NAMES: tuple[str, ...] = tuple(x.name for x in FEATURES if x.part == "after")
ACTION_INDEX: int = FEATURE_NAMES.index("action")
N_FEATURES = len(FEATURES)
N_STATE = len(STATE_NAMES)
assert N_FEATURES == 51 and N_STATE == 37 and len(AFTER_NAMES) == 13


def state_vector(obs: RoundObservation, robot: ExpressiveState) -> np.ndarray:
    """The 37 state columns for an observation and the robot's state at decision time."""
    v: list[float] = [
        obs.time_from_last_question,
        float(obs.number_of_question_asked),
        obs.time_from_last_event,
        float(obs.silence_detected),
        obs.user_speech_time,
    ]
    v += list(obs.emotion_vector())
    v += list(obs.gaze_vector())
    v += [1.0 if robot.gaze_strategy == s else 0.0 for s in GAZE_STRATEGIES]
    for attr in ("volume", "speech_rate", "pitch"):
        v += [1.0 if getattr(robot, attr) == lv else 0.0 for lv in LEVELS]
    v += [1.0 if robot.gesture_style == g else 0.0 for g in GESTURE_STYLES]
    v += [1.0 if robot.movements else 0.0, 1.0 if robot.gaze else 0.0]
    v += [float(obs.triggered.get(e, 0)) for e in TRIGGERED_EVENTS]
    return np.asarray(v, dtype=np.float64)


def after_vector(obs: RoundObservation) -> np.ndarray:
    """The 13 'after' columns of an observation."""
    return np.concatenate([obs.emotion_vector(), obs.gaze_vector()])


def sample_vector(
    before: RoundObservation, robot: ExpressiveState, action: str, after: RoundObservation
) -> np.ndarray:
    """All 51 columns: state before (with the robot's state when it chose), action, after."""
    return np.concatenate(
        [state_vector(before, robot), [float(ADAPTIVE_ACTIONS.index(action))], after_vector(after)]
    )


def candidate_matrix(
    state: Sequence[float] | np.ndarray, actions: Sequence[str] = ADAPTIVE_ACTIONS
) -> np.ndarray:
    """Rows ``state + action`` (38 columns) for every candidate action: one batched model call.

    User models predict the reaction label from the state and the action (the 'after' columns
    are what the model must anticipate, so they are not model inputs).
    """
    s = np.asarray(state, dtype=np.float64).reshape(1, -1)
    if s.shape[1] != N_STATE:
        raise ValueError(f"state has {s.shape[1]} columns, expected {N_STATE}")
    idx = np.array([[float(ADAPTIVE_ACTIONS.index(a))] for a in actions])
    return np.hstack([np.repeat(s, len(actions), axis=0), idx])


#: The columns a user model takes as input (state + action).
MODEL_INPUT_NAMES: tuple[str, ...] = STATE_NAMES + ("action",)


def _round_half_up(x: float) -> int:
    return int(np.floor(x + 0.5))


def _columns(values: Sequence[float] | np.ndarray, names: Sequence[str]) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.shape[0] != len(names):
        raise ValueError(f"expected {len(names)} columns, got {v.shape[0]}")
    return {n: float(x) for n, x in zip(names, v, strict=True)}


def _shares(col: Mapping[str, float], prefix: str, names: Sequence[str]) -> dict[str, float]:
    return {x: col[f"{prefix}{x}"] for x in names if col[f"{prefix}{x}"] > 0}


def _decode_robot(col: Mapping[str, float]) -> ExpressiveState:
    def onehot(prefix: str, values: Sequence[str]) -> str:
        return max(values, key=lambda x: col[f"{prefix}{x}"])  # the first of equal maxima

    return ExpressiveState(
        volume=onehot("robot_state_volume_", LEVELS),
        speech_rate=onehot("robot_state_speech_rate_", LEVELS),
        pitch=onehot("robot_state_pitch_", LEVELS),
        gesture_style=onehot("robot_state_gesture_", GESTURE_STYLES),
        movements=col["robot_state_movements_on"] >= 0.5,
        gaze=col["robot_state_gaze_on"] >= 0.5,
        gaze_strategy=onehot("robot_gaze_strategy_", GAZE_STRATEGIES),
    )


def _decode_observation(col: Mapping[str, float]) -> RoundObservation:
    return RoundObservation(
        time_from_last_question=col["time_from_last_question"],
        number_of_question_asked=_round_half_up(col["number_of_question_asked"]),
        time_from_last_event=col["time_from_last_event"],
        silence_detected=_round_half_up(col["silence_detected"]),
        user_speech_time=col["user_speech_time"],
        emotions=_shares(col, "emotion_", EMOTIONS),
        gaze=_shares(col, "gaze_looking_on_", GAZE_DIRECTIONS),
        triggered={e: _round_half_up(col[f"triggered_events_{e}"]) for e in TRIGGERED_EVENTS},
    )


def decode_state(state: Sequence[float] | np.ndarray) -> tuple[RoundObservation, ExpressiveState]:
    """Invert :func:`state_vector`: the observation and the robot's state of 37 state columns
    (counts and flags rounded half up; emotion and gaze shares kept where positive)."""
    col = _columns(state, STATE_NAMES)
    return _decode_observation(col), _decode_robot(col)


def decode_robot(state: Sequence[float] | np.ndarray) -> ExpressiveState:
    """The robot's expressive state from the robot columns of a 37-column state row."""
    return _decode_robot(_columns(state, STATE_NAMES))


def split_sample(
    vec: Sequence[float] | np.ndarray,
) -> tuple[RoundObservation, ExpressiveState, str, RoundObservation]:
    """Invert :func:`sample_vector`: ``(before, robot_before, action, after)`` from 51 columns.

    The 'after' observation has only its emotion and gaze shares (the other after-columns are
    not part of a sample); used to explain a dataset row.
    """
    col = _columns(vec, FEATURE_NAMES)
    after = RoundObservation(
        emotions=_shares(col, "after_emotion_", EMOTIONS),
        gaze=_shares(col, "after_gaze_looking_on_", GAZE_DIRECTIONS),
    )
    action = ADAPTIVE_ACTIONS[_round_half_up(col["action"])]
    return _decode_observation(col), _decode_robot(col), action, after

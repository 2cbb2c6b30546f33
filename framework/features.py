"""The 51 features of a sample, defined once (SPEC section 6, the paper's Table 1).

A sample has three parts: the **state** observed before the robot's action (37 columns), the
**action** (1 column, the index into :data:`framework.robot.ADAPTIVE_ACTIONS`), and what was
observed **after** it (13 columns: 7 emotion shares and 6 gaze shares). Plus the label
(``good``, ``bad``, ``neutral``) from the expert system. Every column has a name, a group, a
type and a range; :data:`FEATURE_SCHEMA_VERSION` changes whenever the layout does, and model
files record it.

The raw-to-feature conversion lives here too, so the live path (perception events on the bus)
and the batch path (the simulator's generated events) compute samples with the same code:
:func:`observe_round` turns one round's timed perception events into a
:class:`RoundObservation`; :func:`state_vector` and :func:`sample_vector` lay observations and
the robot's state out as columns.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from framework.events import (
    EMOTIONS,
    GAZE_DIRECTIONS,
    GAZE_STRATEGIES,
    EmotionSample,
    Event,
    FaceFound,
    FaceLost,
    GazeSample,
    QuestionDetected,
    SilenceDetected,
    SpeechEnded,
    SpeechStarted,
)
from framework.robot import ADAPTIVE_ACTIONS, GESTURE_STYLES, LEVELS, ExpressiveState

FEATURE_SCHEMA_VERSION = "1.0"
LABELS: tuple[str, ...] = ("bad", "neutral", "good")

#: Seconds of user speech that map to ``user_speech_time == 1``.
MAX_SPEECH_S = 60.0
#: Triggered-event columns (events that happened in the round).
TRIGGERED_EVENTS: tuple[str, ...] = ("question_detected", "face_lost")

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
        Feature("time_from_last_question", "time_from_last_question", "state", "float", 0, 1,
                "time since the user's last question in the round, scaled to the round; 1 if none"),
        Feature("number_of_question_asked", "number_of_question_asked", "state", "int", 0, 20,
                "questions the user asked in the round"),
        Feature("time_from_last_event", "time_from_last_event", "state", "float", 0, 1,
                "time since the last user event in the round, scaled to the round"),
        Feature("silence_detected", "silence_detected", "state", "binary", 0, 1,
                "the user fell silent long enough to end the round"),
        Feature("user_speech_time", "user_speech_time", "state", "float", 0, 1,
                f"seconds the user spoke, divided by {MAX_SPEECH_S:g} and capped at 1"),
    ]
    f += [Feature(f"emotion_{e}", "emotion", "state", "float", 0, 1,
                  f"share of {e} among the top 3 emotions observed") for e in EMOTIONS]
    f += [Feature(f"gaze_looking_on_{g}", "gaze_looking_on", "state", "float", 0, 1,
                  f"share of gaze samples towards {g}") for g in GAZE_DIRECTIONS]
    f += [Feature(f"robot_gaze_strategy_{s}", "robot_gaze_strategy", "state", "binary", 0, 1,
                  f"robot gaze strategy is {s}") for s in GAZE_STRATEGIES]
    for attr in ("volume", "speech_rate", "pitch"):
        f += [Feature(f"robot_state_{attr}_{lv}", "robot_state", "state", "binary", 0, 1,
                      f"robot {attr} level is {lv}") for lv in LEVELS]
    f += [Feature(f"robot_state_gesture_{g}", "robot_state", "state", "binary", 0, 1,
                  f"robot gesture style is {g}") for g in GESTURE_STYLES]
    f += [Feature("robot_state_movements_on", "robot_state", "state", "binary", 0, 1,
                  "robot body movements are on"),
          Feature("robot_state_gaze_on", "robot_state", "state", "binary", 0, 1,
                  "robot gaze behaviour is on")]
    f += [Feature(f"triggered_events_{e}", "triggered_events", "state", "binary", 0, 1,
                  f"event {e} happened in the round") for e in TRIGGERED_EVENTS]
    f.append(Feature("action", "action", "action", "category", 0, len(ADAPTIVE_ACTIONS) - 1,
                     "index of the robot's adaptive action in ADAPTIVE_ACTIONS"))
    f += [Feature(f"after_emotion_{e}", "after_emotion", "after", "float", 0, 1,
                  f"share of {e} after the action") for e in EMOTIONS]
    f += [Feature(f"after_gaze_looking_on_{g}", "after_gaze_looking_on", "after", "float", 0, 1,
                  f"share of gaze towards {g} after the action") for g in GAZE_DIRECTIONS]
    return tuple(f)


FEATURES: tuple[Feature, ...] = _build()
FEATURE_NAMES: tuple[str, ...] = tuple(x.name for x in FEATURES)
STATE_NAMES: tuple[str, ...] = tuple(x.name for x in FEATURES if x.part == "state")
AFTER_NAMES: tuple[str, ...] = tuple(x.name for x in FEATURES if x.part == "after")
ACTION_INDEX: int = FEATURE_NAMES.index("action")
N_FEATURES = len(FEATURES)
N_STATE = len(STATE_NAMES)
assert N_FEATURES == 51 and N_STATE == 37 and len(AFTER_NAMES) == 13


@dataclass(frozen=True)
class RoundObservation:
    """What the robot perceived of the user in one round (its 'before' or 'after' part)."""

    time_from_last_question: float = 1.0
    number_of_question_asked: int = 0
    time_from_last_event: float = 1.0
    silence_detected: int = 0
    user_speech_time: float = 0.0
    emotions: Mapping[str, float] = field(default_factory=lambda: {"neutral": 1.0})
    gaze: Mapping[str, float] = field(default_factory=lambda: {"contact": 1.0})
    triggered: Mapping[str, int] = field(default_factory=dict)

    def emotion_vector(self) -> np.ndarray:
        return np.array([float(self.emotions.get(e, 0.0)) for e in EMOTIONS])

    def gaze_vector(self) -> np.ndarray:
        return np.array([float(self.gaze.get(g, 0.0)) for g in GAZE_DIRECTIONS])

    def to_dict(self) -> dict[str, Any]:
        return {
            "time_from_last_question": self.time_from_last_question,
            "number_of_question_asked": self.number_of_question_asked,
            "time_from_last_event": self.time_from_last_event,
            "silence_detected": self.silence_detected,
            "user_speech_time": self.user_speech_time,
            "emotions": {e: float(self.emotions.get(e, 0.0)) for e in EMOTIONS},
            "gaze": {g: float(self.gaze.get(g, 0.0)) for g in GAZE_DIRECTIONS},
            "triggered": {t: int(self.triggered.get(t, 0)) for t in TRIGGERED_EVENTS},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RoundObservation:
        return cls(
            time_from_last_question=float(d.get("time_from_last_question", 1.0)),
            number_of_question_asked=int(d.get("number_of_question_asked", 0)),
            time_from_last_event=float(d.get("time_from_last_event", 1.0)),
            silence_detected=int(d.get("silence_detected", 0)),
            user_speech_time=float(d.get("user_speech_time", 0.0)),
            emotions=dict(d.get("emotions", {})),
            gaze=dict(d.get("gaze", {})),
            triggered=dict(d.get("triggered", {})),
        )


def _top3_shares(counts: Counter[str]) -> dict[str, float]:
    if not counts:
        return {"neutral": 1.0}
    # deterministic: by count, then by the canonical emotion order
    ranked = sorted(counts.items(), key=lambda kv: (-kv[1], EMOTIONS.index(kv[0])))[:3]
    total = sum(c for _, c in ranked)
    return {e: c / total for e, c in ranked}


def observe_round(events: Iterable[tuple[float, Event]], duration: float) -> RoundObservation:
    """Summarise one round from its perception events.

    ``events`` are ``(t, event)`` pairs with ``t`` in seconds from the start of the round (the
    moment the robot finished asking); ``duration`` is the round's length in seconds (until
    silence was detected). Events of other kinds are ignored.
    """
    duration = max(float(duration), 1e-9)
    emotions: Counter[str] = Counter()
    gaze: Counter[str] = Counter()
    questions = 0
    last_question: float | None = None
    last_event: float | None = None
    silence = 0
    face_lost = 0
    speech = 0.0
    for t, ev in events:
        cls = type(ev)  # exact-type dispatch first: gaze and emotion samples are most events
        if cls is GazeSample:
            gaze[ev.direction] += 1  # type: ignore[attr-defined]
            continue
        if cls is EmotionSample:
            emotions[ev.emotion] += 1  # type: ignore[attr-defined]
            continue
        if isinstance(ev, GazeSample):
            gaze[ev.direction] += 1
        elif isinstance(ev, EmotionSample):
            emotions[ev.emotion] += 1
        elif isinstance(ev, QuestionDetected):
            questions += 1
            last_question = t
            last_event = t
        elif isinstance(ev, SpeechEnded):
            speech += max(0.0, ev.duration)
            last_event = t
        elif isinstance(ev, SpeechStarted | FaceFound):
            last_event = t
        elif isinstance(ev, FaceLost):
            face_lost = 1
            last_event = t
        elif isinstance(ev, SilenceDetected):
            silence = 1
    for key in [k for k in gaze if k not in GAZE_DIRECTIONS]:
        del gaze[key]
    for key in [k for k in emotions if k not in EMOTIONS]:
        del emotions[key]
    n_gaze = sum(gaze.values())
    gaze_shares = ({g: c / n_gaze for g, c in gaze.items()} if n_gaze else {"contact": 1.0})

    def scaled(t: float | None) -> float:
        return 1.0 if t is None else min(1.0, max(0.0, (duration - t) / duration))

    return RoundObservation(
        time_from_last_question=scaled(last_question),
        number_of_question_asked=questions,
        time_from_last_event=scaled(last_event),
        silence_detected=silence,
        user_speech_time=min(1.0, speech / MAX_SPEECH_S),
        emotions=_top3_shares(emotions),
        gaze=gaze_shares,
        triggered={"question_detected": int(questions > 0), "face_lost": face_lost},
    )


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


def sample_vector(before: RoundObservation, robot: ExpressiveState, action: str,
                  after: RoundObservation) -> np.ndarray:
    """All 51 columns: state before (with the robot's state when it chose), action, after."""
    return np.concatenate([state_vector(before, robot),
                           [float(ADAPTIVE_ACTIONS.index(action))],
                           after_vector(after)])


def candidate_matrix(state: Sequence[float] | np.ndarray,
                     actions: Sequence[str] = ADAPTIVE_ACTIONS) -> np.ndarray:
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


def split_sample(vec: Sequence[float] | np.ndarray
                 ) -> tuple[RoundObservation, ExpressiveState, str, RoundObservation]:
    """Invert :func:`sample_vector`: ``(before, robot_before, action, after)`` from 51 columns.

    The 'after' observation has only its emotion and gaze shares (the other after-columns are
    not part of a sample); used to explain a dataset row.
    """
    v = np.asarray(vec, dtype=np.float64).reshape(-1)
    if v.shape[0] != N_FEATURES:
        raise ValueError(f"a sample has {N_FEATURES} columns, got {v.shape[0]}")
    col = {n: float(x) for n, x in zip(FEATURE_NAMES, v, strict=True)}

    def onehot(prefix: str, values: Sequence[str]) -> str:
        return max(values, key=lambda x: col[f"{prefix}{x}"])

    robot = ExpressiveState(
        volume=onehot("robot_state_volume_", LEVELS), speech_rate=onehot("robot_state_speech_rate_", LEVELS),
        pitch=onehot("robot_state_pitch_", LEVELS),
        gesture_style=onehot("robot_state_gesture_", GESTURE_STYLES),
        movements=col["robot_state_movements_on"] >= 0.5, gaze=col["robot_state_gaze_on"] >= 0.5,
        gaze_strategy=onehot("robot_gaze_strategy_", GAZE_STRATEGIES))
    before = RoundObservation(
        time_from_last_question=col["time_from_last_question"],
        number_of_question_asked=int(round(col["number_of_question_asked"])),
        time_from_last_event=col["time_from_last_event"],
        silence_detected=int(round(col["silence_detected"])),
        user_speech_time=col["user_speech_time"],
        emotions={e: col[f"emotion_{e}"] for e in EMOTIONS if col[f"emotion_{e}"] > 0},
        gaze={g: col[f"gaze_looking_on_{g}"] for g in GAZE_DIRECTIONS if col[f"gaze_looking_on_{g}"] > 0},
        triggered={e: int(round(col[f"triggered_events_{e}"])) for e in TRIGGERED_EVENTS})
    after = RoundObservation(
        emotions={e: col[f"after_emotion_{e}"] for e in EMOTIONS if col[f"after_emotion_{e}"] > 0},
        gaze={g: col[f"after_gaze_looking_on_{g}"] for g in GAZE_DIRECTIONS
              if col[f"after_gaze_looking_on_{g}"] > 0})
    action = ADAPTIVE_ACTIONS[int(round(col["action"]))]
    return before, robot, action, after

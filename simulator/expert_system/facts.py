"""The facts the expert system reasons about: the vocabulary of the rule files.

One sample (what the robot saw before its action, its expressive state, the action, what it saw
after) becomes these facts, asserted before the rules run:

* one ``sample`` fact with the fields of :data:`SAMPLE_FIELDS`: every numeric feature by its
  feature name (``after_emotion_happy``, ``gaze_looking_on_contact``, ...), the robot's state
  and action as words (``volume == high``, ``action == louder``) and a few sums that make rules
  readable (``pos_after`` = happy + surprise share after the action, ``d_contact`` = change of
  eye contact, ...);
* one ``emotion`` fact per emotion among the top 3 observed after the action (fields ``value``,
  ``share``) and one ``emotion_before`` fact per emotion observed before it;
* one ``gaze`` fact per gaze direction observed after the action (``value``, ``share``).

Derived facts (``emit positive_emotion``) have no fields; they exist or not.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from framework.core.events import EMOTIONS, GAZE_DIRECTIONS, GAZE_STRATEGIES
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, GESTURE_STYLES, LEVELS, ExpressiveState
from framework.interaction.features import FEATURE_NAMES, sample_vector
from framework.interaction.observation import RoundObservation
from simulator.behaviour.emotion_model import NEGATIVE, POSITIVE

ON_OFF: tuple[str, ...] = ("on", "off")

#: Categorical fields of the ``sample`` fact and their allowed values.
CATEGORY_FIELDS: dict[str, tuple[str, ...]] = {
    "action": ADAPTIVE_ACTIONS,
    "volume": LEVELS,
    "speech_rate": LEVELS,
    "pitch": LEVELS,
    "gesture": GESTURE_STYLES,
    "movements": ON_OFF,
    "robot_gaze": ON_OFF,
    "strategy": GAZE_STRATEGIES,
}

#: Readable sums over feature groups (all derived from the 51 features), with their meaning.
AGGREGATE_FIELDS: dict[str, str] = {
    "pos_before": "happy + surprise share before the action",
    "neg_before": "angry + disgust + fear + sad share before the action",
    "neu_before": "neutral share before the action",
    "pos_after": "happy + surprise share after the action",
    "neg_after": "angry + disgust + fear + sad share after the action",
    "neu_after": "neutral share after the action",
    "valence_before": "pos_before - neg_before",
    "valence_after": "pos_after - neg_after",
    "d_valence": "valence_after - valence_before (the emotional change)",
    "d_pos": "pos_after - pos_before",
    "d_neg": "neg_after - neg_before",
    "contact_before": "eye-contact share before the action",
    "contact_after": "eye-contact share after the action",
    "d_contact": "contact_after - contact_before",
    "side_after": "left + right gaze share after the action",
    "down_after": "downward gaze share after the action",
    "up_after": "upward gaze share after the action",
    "speech": "user_speech_time before the action (0..1)",
    "questions": "questions the user asked in the round before the action",
    "face_lost": "1 if the face was lost in the round before the action",
    "changed": "1 if the action changed the robot's expressive state (0: no-op, e.g. louder at high)",
}

NUMERIC_FIELDS: frozenset[str] = frozenset(n for n in FEATURE_NAMES if n != "action") | frozenset(
    AGGREGATE_FIELDS
)

#: Facts the engine asserts from a sample, and the fields they carry.
BASE_FACTS: dict[str, dict[str, tuple[str, ...] | None]] = {
    "sample": {**{f: None for f in NUMERIC_FIELDS}, **CATEGORY_FIELDS},
    "emotion": {"value": EMOTIONS, "share": None},
    "emotion_before": {"value": EMOTIONS, "share": None},
    "gaze": {"value": GAZE_DIRECTIONS, "share": None},
}


_NUMERIC_INDEX = np.array([i for i, n in enumerate(FEATURE_NAMES) if n != "action"])
_NUMERIC_NAMES = tuple(FEATURE_NAMES[i] for i in _NUMERIC_INDEX)


def _onoff(b: bool) -> str:
    return "on" if b else "off"


def sample_fields(
    before: RoundObservation,
    robot: ExpressiveState,
    action: str,
    after: RoundObservation,
    features: np.ndarray | None = None,
) -> dict[str, Any]:
    """The fields of the ``sample`` fact (numbers rounded to 6 decimals, as in the dataset).

    ``features`` is the sample's 51-column vector if the caller has it already.
    """
    vec = sample_vector(before, robot, action, after) if features is None else features
    d: dict[str, Any] = dict(zip(_NUMERIC_NAMES, np.round(vec[_NUMERIC_INDEX], 6).tolist(), strict=True))
    eb, ea = before.emotions, after.emotions
    pos_b = sum(float(eb.get(e, 0.0)) for e in POSITIVE)
    neg_b = sum(float(eb.get(e, 0.0)) for e in NEGATIVE)
    pos_a = sum(float(ea.get(e, 0.0)) for e in POSITIVE)
    neg_a = sum(float(ea.get(e, 0.0)) for e in NEGATIVE)
    cb = float(before.gaze.get("contact", 0.0))
    ca = float(after.gaze.get("contact", 0.0))
    agg = {
        "pos_before": pos_b,
        "neg_before": neg_b,
        "neu_before": float(eb.get("neutral", 0.0)),
        "pos_after": pos_a,
        "neg_after": neg_a,
        "neu_after": float(ea.get("neutral", 0.0)),
        "valence_before": pos_b - neg_b,
        "valence_after": pos_a - neg_a,
        "d_valence": (pos_a - neg_a) - (pos_b - neg_b),
        "d_pos": pos_a - pos_b,
        "d_neg": neg_a - neg_b,
        "contact_before": cb,
        "contact_after": ca,
        "d_contact": ca - cb,
        "side_after": float(after.gaze.get("left", 0.0)) + float(after.gaze.get("right", 0.0)),
        "down_after": float(after.gaze.get("down", 0.0)),
        "up_after": float(after.gaze.get("up", 0.0)),
        "speech": float(before.user_speech_time),
        "questions": float(before.number_of_question_asked),
        "face_lost": float(before.triggered.get("face_lost", 0)),
        "changed": float(robot.apply(action) != robot),
    }
    d.update({k: round(v, 6) for k, v in agg.items()})
    d.update(
        {
            "action": action,
            "volume": robot.volume,
            "speech_rate": robot.speech_rate,
            "pitch": robot.pitch,
            "gesture": robot.gesture_style,
            "movements": _onoff(robot.movements),
            "robot_gaze": _onoff(robot.gaze),
            "strategy": robot.gaze_strategy,
        }
    )
    return d


def share_facts(kind: str, shares: dict[str, float] | Any) -> list[dict[str, Any]]:
    """``emotion`` / ``emotion_before`` / ``gaze`` facts: one per observed value with its share."""
    return [
        {"kind": kind, "value": k, "share": round(float(v), 6)}
        for k, v in sorted(shares.items())
        if float(v) > 0.0
    ]

"""What the robot perceived of the user in one round.

:func:`observe_round` turns one round's timed perception events into a
:class:`RoundObservation` (the 'before' or 'after' part of a sample); the live path (perception
events on the bus) and the batch path (the simulator's generated events) use the same code.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from framework.core.events import (
    EMOTIONS,
    GAZE_DIRECTIONS,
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

#: Seconds of user speech that map to ``user_speech_time == 1``.
MAX_SPEECH_S = 60.0
#: Triggered-event columns (events that happened in the round).
TRIGGERED_EVENTS: tuple[str, ...] = ("question_detected", "face_lost")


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
    gaze_shares = {g: c / n_gaze for g, c in gaze.items()} if n_gaze else {"contact": 1.0}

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

"""The person in front of the stand-in robot: who reacts, and how a reaction becomes NAOqi data.

A :class:`PersonDriver` answers the robot's questions with timed framework events
(``[(t_seconds, Event), ...]``, ``t`` from the end of the question) - exactly what
:meth:`simulator.user.simulated_user.SimulatedUser.answer` returns.
:class:`SimulatedPersonDriver` is that simulated user
(:func:`simulator.user.persona_user.create_user`); :class:`ScriptedPersonDriver` replays fixed
reactions (tests).

:func:`naoqi_effects` turns one framework event into what a real robot's perception would put
into ALMemory - the inverse of the backend's mapping (:mod:`framework.robots.naoqi.perception`):

==========================  =========================================================================
framework event             NAOqi effect (ALMemory)
==========================  =========================================================================
``FaceFound``               face present: ``FaceDetected`` raised with one face (and repeated at
                            the camera rate while present); ``PeoplePerception/PeopleList`` = [id]
``FaceLost``                ``FaceDetected`` raised with ``[]``
``GazeSample("contact")``   ``GazeAnalysis/PersonStartsLookingAtRobot`` (on the change)
``GazeSample(other)``       ``PeoplePerception/Person/<id>/HeadAngles`` = angles of that direction;
                            ``GazeAnalysis/PersonStopsLookingAtRobot`` (on the change)
``EmotionSample(e)``        ``PeoplePerception/Person/<id>/ExpressionProperties`` = scores with e
                            best (fear/disgust: a flat, unconfident vector); ALMood's state too
``SpeechStarted``           ``SpeechDetected`` 1, ``SoundDetected`` [[0, 1, 0.9, t]]
``QuestionDetected(text)``  nothing yet during an utterance: the question is part of what is heard
                            (outside one: ``WordRecognized`` [text, 0.8] at once)
``SpeechEnded(text)``       ``WordRecognized`` [phrase, 0.8], one for the utterance; ``SpeechDetected``
                            0, ``SoundDetected`` [[0, 0, 0.9, t]]
``SilenceDetected``         nothing: the robot infers silence itself
==========================  =========================================================================

Speech is recognised as ALSpeechRecognition does it: one ``WordRecognized`` per utterance, at its
end, holding the phrase heard (``[phrase_1, confidence_1, ...]`` are alternative hypotheses of
that one recognition, not successive phrases). The phrase is the utterance's text (the simulated
user's ``SpeechEnded.text`` already ends with the questions asked in it), followed by any question
of the utterance it does not contain (one without text as the spotted opener ``<...> what <...>``);
the backend then finds the utterance's questions in it, one ``QuestionDetected`` each.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from framework.core.events import (
    EmotionSample,
    Event,
    FaceFound,
    FaceLost,
    GazeSample,
    QuestionDetected,
    SpeechEnded,
    SpeechStarted,
)
from framework.interaction.expressive_state import ExpressiveState
from framework.robots.naoqi import mapping

TimedEvent = tuple[float, Event]
#: The stand-in's person id in ``PeoplePerception/Person/<id>/...``.
PERSON_ID = 17301
#: The face id in ``FaceDetected`` (ExtraInfo[0]).
FACE_ID = 1
QUESTION_WORDS = "<...> what <...>"


class PersonDriver(Protocol):
    """Who sits in front of the stand-in robot."""

    def talk_started(self, talk: int, gaze_strategy: str) -> None:
        """A new talk starts (the robot raised ``AdaptiveHRI/TalkStarted``)."""

    def react(self, prompt: str, robot: ExpressiveState, action: str | None) -> list[TimedEvent]:
        """The reaction to the question ``prompt``, given how the robot spoke and what it changed."""


class SimulatedPersonDriver:
    """The framework's simulated user (persona, individual, seed) as the stand-in's person."""

    def __init__(self, persona: str = "talkative", individual: int | None = None, seed: int = 0) -> None:
        from simulator.user.persona_user import create_user  # heavy: durable_rules

        self.user = create_user(persona, individual, seed)
        self.persona = persona
        self.individual = individual
        self.seed = seed

    def talk_started(self, talk: int, gaze_strategy: str) -> None:
        self.user.start_talk(talk, gaze_strategy)

    def react(self, prompt: str, robot: ExpressiveState, action: str | None) -> list[TimedEvent]:
        return list(self.user.answer(prompt, robot, action))


@dataclass
class ScriptedPersonDriver:
    """Replays the same reaction to every question and records what it was asked (tests)."""

    reaction: Sequence[TimedEvent]

    def __post_init__(self) -> None:
        self.asked: list[tuple[str, ExpressiveState, str | None]] = []
        self.talks: list[tuple[int, str]] = []

    def talk_started(self, talk: int, gaze_strategy: str) -> None:
        self.talks.append((talk, gaze_strategy))

    def react(self, prompt: str, robot: ExpressiveState, action: str | None) -> list[TimedEvent]:
        self.asked.append((prompt, robot, action))
        return list(self.reaction)


@dataclass(frozen=True)
class MemoryEffect:
    """One ALMemory operation: ``raise`` (raiseEvent) or ``insert`` (insertData)."""

    op: str
    key: str
    value: Any


class PersonState:
    """What the robot's perception currently sees of the person (face, gaze, expression)."""

    def __init__(self, gaze_threshold: float = 0.2) -> None:
        self.face_present = True
        #: ALGazeAnalysis has raised nothing yet: the first contact sample raises "starts looking".
        self.looking = False
        self.gaze_threshold = gaze_threshold
        self.mood: dict[str, Any] = neutral_mood()
        #: The person is speaking (between ``SpeechStarted`` and ``SpeechEnded``).
        self.speaking = False
        #: The questions asked in the running utterance (recognised with it, at its end).
        self.questions: list[str] = []


def neutral_mood() -> dict[str, Any]:
    """An ALMood ``PersonState`` with no confident expression."""
    return {
        "valence": [0.0, 0.0],
        "attention": [0.0, 0.0],
        "bodyLanguageState": {"ease": [0.0, 0.0]},
        "smile": [0.0, 0.0],
        "expressions": {
            k: [0.0, 0.0] for k in ("calm", "anger", "joy", "sorrow", "laughter", "excitement", "surprise")
        },
    }


def face_detected_value(timestamp_s: float) -> list[Any]:
    """A ``FaceDetected`` value with one face (layout of ALFaceDetection)."""
    sec = int(timestamp_s)
    usec = int((timestamp_s - sec) * 1e6)
    shape = [0, 0.02, -0.05, 0.18, 0.18]
    extra = [FACE_ID, 0.0, "", [0.0] * 14, [0.0] * 14, [0.0] * 6, [0.0] * 6, [0.0] * 6, [0.0] * 16]
    return [[sec, usec], [[shape, extra], [0, []]], [0.0] * 6, [0.0] * 6, 0]


def head_angles_for(direction: str, threshold: float) -> list[float]:
    """A ``HeadAngles`` value that :func:`~framework.robots.naoqi.mapping.gaze_direction` classifies
    as ``direction``."""
    a = 2.0 * threshold
    return {
        "left": [a, 0.0, 0.0],
        "right": [-a, 0.0, 0.0],
        "down": [0.0, a, 0.0],
        "up": [0.0, -a, 0.0],
        "diagonal": [a, a, 0.0],
        "contact": [0.0, 0.0, 0.0],
    }[direction]


def face_scores_for(emotion: str, strength: float = 0.9) -> list[float]:
    """An ``ExpressionProperties`` value whose best expression is ``emotion``.

    Fear and disgust have no NAOqi expression: they give a flat, low vector (no confident
    expression), which the backend turns into no sample.
    """
    names = [m for _, m in mapping.FACE_EXPRESSIONS]
    if emotion not in names:
        return [0.2] * len(names)
    rest = round((1.0 - strength) / (len(names) - 1), 4)
    return [strength if n == emotion else rest for n in names]


def heard_phrase(text: str, questions: Sequence[str]) -> str:
    """The one phrase recognised for an utterance: its ``text``, then the ``questions`` asked in it
    that the text does not contain (see the module docs)."""
    missing = [q for q in questions if q not in text]
    return " ".join(part for part in (text, *missing) if part)


def naoqi_effects(ev: Event, person: PersonState, now_s: float) -> list[MemoryEffect]:
    """The ALMemory effects of framework event ``ev`` (see the module docs); updates ``person``."""
    pid = PERSON_ID
    out: list[MemoryEffect] = []
    if isinstance(ev, FaceFound):
        person.face_present = True
        out.append(MemoryEffect("insert", "PeoplePerception/PeopleList", [pid]))
        out.append(MemoryEffect("raise", "FaceDetected", face_detected_value(now_s)))
    elif isinstance(ev, FaceLost):
        person.face_present = False
        out.append(MemoryEffect("raise", "FaceDetected", []))
    elif isinstance(ev, GazeSample):
        if ev.direction == "contact":
            out.append(MemoryEffect("insert", f"PeoplePerception/Person/{pid}/HeadAngles", [0.0, 0.0, 0.0]))
            if not person.looking:
                person.looking = True
                out.append(MemoryEffect("raise", "GazeAnalysis/PersonStartsLookingAtRobot", pid))
        else:
            out.append(
                MemoryEffect(
                    "insert",
                    f"PeoplePerception/Person/{pid}/HeadAngles",
                    head_angles_for(ev.direction, person.gaze_threshold),
                )
            )
            if person.looking:
                person.looking = False
                out.append(MemoryEffect("raise", "GazeAnalysis/PersonStopsLookingAtRobot", pid))
    elif isinstance(ev, EmotionSample):
        out.append(
            MemoryEffect(
                "insert", f"PeoplePerception/Person/{pid}/ExpressionProperties", face_scores_for(ev.emotion)
            )
        )
        mood = neutral_mood()
        for key, emotion in mapping.MOOD_EXPRESSIONS.items():
            if emotion == ev.emotion:
                mood["expressions"][key] = [0.9, 1.0]
        person.mood = mood
    elif isinstance(ev, SpeechStarted):
        person.speaking = True
        person.questions = []
        out.append(MemoryEffect("raise", "SpeechDetected", 1))
        out.append(MemoryEffect("raise", "SoundDetected", [[0, 1, 0.9, int(now_s * 1e6)]]))
    elif isinstance(ev, QuestionDetected):
        if person.speaking:
            person.questions.append(ev.text or QUESTION_WORDS)
        else:
            out.append(MemoryEffect("raise", "WordRecognized", [ev.text or QUESTION_WORDS, 0.8]))
    elif isinstance(ev, SpeechEnded):
        phrase = heard_phrase(ev.text, person.questions)
        person.speaking = False
        person.questions = []
        if phrase:
            out.append(MemoryEffect("raise", "WordRecognized", [phrase, 0.8]))
        out.append(MemoryEffect("raise", "SpeechDetected", 0))
        out.append(MemoryEffect("raise", "SoundDetected", [[0, 0, 0.9, int(now_s * 1e6)]]))
    return out

"""A deliberately simple stand-in simulated user (temporary).

Used by the session only until the simulator's :func:`simulator.users.create_user` (Markov
gaze, emotion model, durable_rules expert system) exists; then this module is deleted. It
follows the :class:`~simulator.user.SimulatedUser` contract exactly: a seeded RNG, timed
perception events per answer ending with ``SilenceDetected``, an answer that does not depend
on the prompt's text, and a label from the change of the Eq. 1 reward.
"""

from __future__ import annotations

import random

from framework.events import (
    EmotionSample,
    GazeSample,
    QuestionDetected,
    SilenceDetected,
    SpeechEnded,
    SpeechStarted,
)
from framework.features import RoundObservation
from framework.reward import PAPER_REWARD
from framework.robot import ExpressiveState
from simulator.user import SimulatedUser, TimedEvent

_GAZE = {"human": ("contact", 0.6), "stare": ("contact", 0.45), "random": ("contact", 0.5)}
_AVERT = ("left", "right", "down", "diagonal", "up")


class SimpleUser(SimulatedUser):
    """Talks for a few seconds, looks mostly at the robot, reacts mildly to actions."""

    def __init__(self, persona: str = "talkative", individual: int | None = None, seed: int = 0) -> None:
        self.persona = persona
        self.individual = "" if individual is None else str(individual)
        self._rng = random.Random(f"simple-user-{persona}-{individual}-{seed}")
        self._mood = 0.0
        self._strategy = "human"

    def start_talk(self, talk: int, gaze_strategy: str) -> None:
        self._strategy = gaze_strategy
        self._mood = 0.0

    def answer(self, prompt: str, robot: ExpressiveState, action: str | None) -> list[TimedEvent]:
        rng = self._rng
        if action is not None and action != "nothing":
            self._mood += rng.uniform(-0.3, 0.35)
        self._mood = max(-1.0, min(1.0, self._mood))
        speech = rng.uniform(4.0, 12.0) if self.persona == "talkative" else rng.uniform(1.5, 5.0)
        start = rng.uniform(0.3, 1.2)
        events: list[TimedEvent] = [(start, SpeechStarted())]
        contact, p = _GAZE[robot.gaze_strategy]
        t = 0.0
        while t < start + speech:
            events.append((t, GazeSample(direction=contact if rng.random() < p + 0.2 * self._mood
                                         else rng.choice(_AVERT))))
            t += 0.5
        t = 0.2
        while t < start + speech:
            happy = rng.random() < 0.3 + 0.3 * self._mood
            emotion = "happy" if happy else rng.choice(("neutral", "neutral", "surprise", "sad"))
            events.append((t, EmotionSample(emotion=emotion, confidence=round(rng.uniform(0.5, 1.0), 3))))
            t += 1.0
        if rng.random() < 0.15:
            events.append((start + speech * 0.8, QuestionDetected(text="Could you repeat that?")))
        end = start + speech
        events.append((end, SpeechEnded(duration=round(speech, 3), text="(answer)")))
        events.append((end + 1.5, SilenceDetected(duration=1.5)))
        events.sort(key=lambda te: te[0])
        return events

    def judge(self, before: RoundObservation, robot_before: ExpressiveState, action: str,
              after: RoundObservation) -> str:
        r = PAPER_REWARD(before, after)
        return "good" if r > 0.25 else "bad" if r < -0.25 else "neutral"



def create_user(persona: str = "talkative", individual: int | None = None, seed: int = 0) -> SimulatedUser:
    """Same signature as :func:`simulator.users.create_user`."""
    return SimpleUser(persona, individual, seed)

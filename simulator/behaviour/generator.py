"""The per-round raw data generator: the simulated person's answer as perception events.

For every round (the robot asks, the user answers) the generator

1. computes the person's **comfort** with the robot's expressive state
   (:meth:`~simulator.behaviour.persona.Persona.comfort`: the robot's state scored against the preferred
   one, -1..1) and the **latent quality** of the robot's last adaptive action,
   ``quality = comfort_gain * (comfort(after) - comfort(before))``, minus ``idle_penalty``
   when the robot changed nothing while the person was uncomfortable, and minus
   ``change_penalty`` (personas that dislike changes) when it changed anything;
2. sets the latent **mood**: ``mood = mood_base + comfort_gain * comfort(after) + noise +
   (idle penalty) - (change penalty)`` where the noise is AR(1) (``carry_over``, ``mood_sd``).
   A preferred action raises the mood for good (until another action changes the state), so
   positive emotion and eye contact rise, which is what the reward of Eq. 1 rewards;
3. produces timed raw events, exactly the kinds a physical robot's perception publishes:
   speech started/ended segments (answer length from talkativeness and mood), questions the
   user asks (Poisson in the speech time), gaze samples from the Markov chain of
   :mod:`simulator.behaviour.gaze_model`, emotion samples from
   :mod:`simulator.behaviour.emotion_model`, sometimes a
   lost face (and found again), and the silence that ends the round.

What the robot perceives is a noisy view of the latent state (mood noise, recognition
confusion, finite samples), so a model that learns from the perceived features cannot be
perfect. The generator is seeded per talk (persona, individual, seed, talk), and
:meth:`Generator.answer` does not look at the prompt's text.

**Common random numbers** (``per_round_streams=True``, for paired comparisons of decision
policies): every answer draws from its own stream, seeded by (persona, individual, seed, talk,
round), instead of continuing the talk's stream. Two policies that put the robot in the same
states then meet exactly the same person, and the paired difference of their rewards comes
from their decisions, not from the number of random draws earlier rounds happened to use. The
distribution of a talk is the same either way; the default (one stream per talk) is what the
datasets, the live path and every other experiment use.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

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
from framework.interaction.expressive_state import ExpressiveState
from simulator.behaviour.emotion_model import emotion_distribution, sample_emotions
from simulator.behaviour.gaze_model import CONTACT, gaze_chain, target_contact
from simulator.behaviour.persona import Persona

TimedEvent = tuple[float, Event]

#: The comfort below which doing nothing is a missed chance (``idle_penalty``).
IDLE_COMFORT = 0.3

# Events are immutable, so one instance per kind is shared by all rounds (fast, same data).
_GAZE_EVENTS = tuple(GazeSample(source="sim", direction=d) for d in GAZE_DIRECTIONS)
_EMOTION_EVENTS = tuple(EmotionSample(source="sim", emotion=e, confidence=1.0) for e in EMOTIONS)
_SPEECH_STARTED = SpeechStarted(source="sim")
_FACE_LOST = FaceLost(source="sim")
_FACE_FOUND = FaceFound(source="sim")


@dataclass(frozen=True)
class RoundTruth:
    """The latent state behind one generated round (for explanations and tests)."""

    quality: float
    mood: float
    comfort: float
    contact_target: float
    speech_s: float
    questions: int
    face_lost: bool


def _poisson(rng: random.Random, lam: float) -> int:
    if lam <= 0:
        return 0
    limit = math.exp(-lam)
    k, p = 0, 1.0
    while True:
        p *= rng.random()
        if p <= limit:
            return k
        k += 1


class Generator:
    """Generates the rounds of one person's talks."""

    def __init__(self, persona: Persona, seed: int = 0, *, per_round_streams: bool = False) -> None:
        self.persona = persona
        self.seed = int(seed)
        self.per_round_streams = per_round_streams
        self.talk = 0
        self.round = 0
        self.rng = random.Random(0)
        self.mood = 0.0
        self.noise = 0.0
        self.gaze_state = CONTACT
        self.strategy = "human"
        self.last_truth: RoundTruth | None = None
        self.start_talk(0, "human", ExpressiveState())

    def start_talk(self, talk: int, gaze_strategy: str, robot: ExpressiveState) -> None:
        """Reset for a new talk: a fresh seeded RNG, a mood from the comfort with ``robot``."""
        p = self.persona
        self.rng = random.Random(f"hri-user|{p.name}|{p.individual}|{self.seed}|{talk}")
        # what the person says is drawn apart, so the texts never change the behaviour
        self.text_rng = random.Random(f"hri-text|{p.name}|{p.individual}|{self.seed}|{talk}")
        self.talk, self.round = talk, 0
        self.strategy = gaze_strategy
        self.gaze_state = CONTACT
        self.noise = self.rng.gauss(0.0, p.noise["mood_sd"])
        self.mood = p.reaction["mood_base"] + p.reaction["comfort_gain"] * p.comfort(robot) + self.noise
        self.last_truth = None

    def start_talk_state(self, robot: ExpressiveState) -> None:
        """Set the mood from the robot's state at the first answer of a talk (no RNG draw)."""
        p = self.persona
        self.mood = p.reaction["mood_base"] + p.reaction["comfort_gain"] * p.comfort(robot) + self.noise

    def quality(self, robot_before: ExpressiveState, robot: ExpressiveState, action: str | None) -> float:
        """The latent quality of ``action`` (which turned ``robot_before`` into ``robot``)."""
        if action is None:
            return 0.0
        p = self.persona
        before, after = p.comfort(robot_before), p.comfort(robot)
        q = p.reaction["comfort_gain"] * (after - before)
        if robot == robot_before and after < IDLE_COMFORT:
            q -= p.reaction["idle_penalty"]
        change = p.reaction.get("change_penalty", 0.0)
        if change and robot != robot_before:
            q -= change
        return q

    def answer(
        self, robot_before: ExpressiveState, robot: ExpressiveState, action: str | None
    ) -> list[TimedEvent]:
        """One round's timed perception events (seconds from the end of the robot's question)."""
        p = self.persona
        if self.per_round_streams:
            self.rng = random.Random(
                f"hri-user|{p.name}|{p.individual}|{self.seed}|{self.talk}|r{self.round}"
            )
        self.round += 1
        rng = self.rng
        q = self.quality(robot_before, robot, action)
        comfort = p.comfort(robot)
        carry = float(p.emotions["carry_over"])
        if action is not None:
            self.noise = carry * self.noise + rng.gauss(0.0, p.noise["mood_sd"])
            idle = p.reaction["idle_penalty"] if (robot == robot_before and comfort < IDLE_COMFORT) else 0.0
            self.mood = p.reaction["mood_base"] + p.reaction["comfort_gain"] * comfort + self.noise - idle
            change = p.reaction.get("change_penalty", 0.0)
            if change and robot != robot_before:
                self.mood -= change
        mood = max(-2.5, min(2.5, self.mood))

        # ---- speech: segments, pauses, questions
        sp = p.speech
        mean = float(sp["mean_s"]) * p.talkativeness * math.exp(0.2 * mood)
        sigma = float(sp["sigma"])
        speech_s = min(3.0 * mean, max(1.0, mean * math.exp(rng.gauss(-0.5 * sigma * sigma, sigma))))
        lo, hi = (int(x) for x in sp["utterances"])
        k = rng.randint(lo, hi)
        weights = [0.5 + rng.random() for _ in range(k)]
        wsum = sum(weights)
        events: list[TimedEvent] = []
        t = rng.uniform(*(float(x) for x in sp["latency_s"]))
        n_questions = _poisson(rng, p.question_rate * speech_s)
        q_segments = sorted(rng.randrange(k) for _ in range(n_questions))
        phrases, say = p.phrases, self.text_rng.choice
        for i, w in enumerate(weights):
            d = speech_s * w / wsum
            events.append((t, _SPEECH_STARTED))
            start, t = t, t + d
            n_q = q_segments.count(i)
            asked = [say(phrases["questions"]) for _ in range(n_q)]
            for j, question in enumerate(asked):  # spread over the segment; the last one ends it
                events.append((start + d * (j + 1) / n_q, QuestionDetected(source="sim", text=question)))
            heard = " ".join([say(phrases["answers"]), *asked])
            events.append((t, SpeechEnded(source="sim", duration=round(d, 3), text=heard)))
            if i < k - 1:
                t += rng.uniform(*(float(x) for x in sp["pause_s"]))
        silence_s = float(sp["silence_s"])
        end = t + silence_s

        # ---- face lost (more likely when the person is unhappy and looks away)
        lost_rate = p.noise["face_lost_rate"] * (1.5 if mood < -0.5 else 1.0)
        face_lost = rng.random() < lost_rate
        lost_from = lost_to = -1.0
        if face_lost:
            lost_from = rng.uniform(0.0, max(0.1, t - 1.0))
            lost_to = min(end - 0.1, lost_from + rng.uniform(0.5, 2.0))
            events.append((lost_from, _FACE_LOST))
            events.append((lost_to, _FACE_FOUND))

        # ---- gaze (Markov chain) and emotion samples over the whole answer
        g = p.gaze
        chain = gaze_chain(g, self.strategy, robot.gaze, mood)
        g_dt = 1.0 / float(g["rate_hz"])
        n_g = max(1, int(end / g_dt))
        dirs, self.gaze_state = chain.sample(rng, self.gaze_state, n_g, p.noise["gaze_confusion"])
        ge = _GAZE_EVENTS
        if face_lost:
            events += [
                (j * g_dt, ge[d_i]) for j, d_i in enumerate(dirs) if not (lost_from <= j * g_dt <= lost_to)
            ]
        else:
            events += [(j * g_dt, ge[d_i]) for j, d_i in enumerate(dirs)]
        e = p.emotions
        e_dt = 1.0 / float(e["rate_hz"])
        n_e = max(3, int(end / e_dt))
        e_dt = min(e_dt, end / n_e)
        dist = emotion_distribution(e, mood)
        ee = _EMOTION_EVENTS
        half = 0.5 * e_dt
        events += [
            (min(end, j * e_dt + half), ee[e_i])
            for j, e_i in enumerate(sample_emotions(rng, dist, n_e, p.noise["emotion_confusion"]))
            if not (lost_from <= j * e_dt <= lost_to)
        ]

        events.sort(key=lambda te: te[0])
        events.append((end, SilenceDetected(source="sim", duration=silence_s)))
        self.last_truth = RoundTruth(
            quality=q,
            mood=mood,
            comfort=comfort,
            contact_target=target_contact(g, self.strategy, robot.gaze, mood),
            speech_s=speech_s,
            questions=n_questions,
            face_lost=face_lost,
        )
        return events

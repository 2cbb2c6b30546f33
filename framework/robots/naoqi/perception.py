"""Perception from the robot onto the bus, with the framework's event contract.

=====================================  ==================================================================
NAOqi                                  framework event (``source`` = ``NaoqiConfig.source``)
=====================================  ==================================================================
``FaceDetected`` non-empty             ``FaceFound(face_id)`` when no face was present
``FaceDetected`` ``[]`` / no event for ``FaceLost(face_id)``
``face_lost_after_s``
``GazeAnalysis/PersonStarts/Stops``    looking state; every ``1/gaze_rate_hz`` s while a face is
``LookingAtRobot`` + ``HeadAngles``    present: ``GazeSample("contact")`` when looking, else the
                                       direction of ``PeoplePerception/Person/<id>/HeadAngles``
``ExpressionProperties`` (or ALMood)   every ``1/emotion_rate_hz`` s while a face is present:
                                       ``EmotionSample(emotion, confidence)`` if confident
``SpeechDetected`` 1 / 0               ``SpeechStarted`` / ``SpeechEnded(duration, text)``, the latter
                                       ``asr_grace_s`` after the end (to collect late words)
``WordRecognized``                     one recognition: the phrase heard in the running utterance
                                       (its text); ``QuestionDetected(text)`` for each question in
                                       it (:func:`mapping.questions_in`)
``SoundDetected`` start / end          activity: holds / re-arms the silence timer
no speech for ``silence_s`` after the  ``SilenceDetected(duration=silence_s)`` - the answer is over
user's speech (answer pending)
=====================================  ==================================================================

What is never produced: fear/disgust emotions (NAOqi has no such expression), gaze samples or
emotions while no face is present, a gaze direction when the head is frontal but ALGazeAnalysis
says "not looking" (no sample), text beyond the ASR vocabulary (ALSpeechRecognition only spots
its vocabulary). Speech events that arrive while the robot itself speaks are dropped (the robot
would hear itself).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable, Callable
from typing import Any

from framework.core.bus import EventBus
from framework.core.clock import Clock
from framework.core.events import (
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
from framework.robots.naoqi import mapping
from framework.robots.naoqi.bridge import QiBridge
from framework.robots.naoqi.config import NaoqiConfig
from framework.robots.naoqi.errors import NaoqiError

log = logging.getLogger("adaptive_hri.naoqi")

#: Wall seconds to wait for the samplers to end at stop().
STOP_TIMEOUT_S = 2.0
#: ALMemory events the perception subscribes to.
EVENT_KEYS: tuple[str, ...] = (
    "FaceDetected",
    "GazeAnalysis/PersonStartsLookingAtRobot",
    "GazeAnalysis/PersonStopsLookingAtRobot",
    "SpeechDetected",
    "WordRecognized",
    "SoundDetected",
)


class NaoqiPerception:
    """Turns the robot's ALMemory events and polled keys into framework perception events."""

    def __init__(
        self, bridge: QiBridge, bus: EventBus, clock: Clock, config: NaoqiConfig, available: frozenset[str]
    ) -> None:
        self.bridge = bridge
        self.bus = bus
        self.clock = clock
        self.config = config
        self.available = available
        self.face_present = False
        self.face_id = 0
        self.person_id: int | None = None
        self.looking = False
        self.user_speaking = False
        self.robot_speaking = False
        self._speech_start = 0.0
        self._words: list[str] = []
        self._last_face = 0.0
        self._answer_pending = False
        self._answer_started = False
        self._sound_active = False
        self._silence_task: asyncio.Task[None] | None = None
        self._end_task: asyncio.Task[None] | None = None
        self._last_duration = 0.0
        self._tasks: set[asyncio.Task[None]] = set()
        self._subscribed: list[str] = []
        self._stopping = False
        self.samples = {"gaze": 0, "emotion": 0}

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Start the extractors, subscribe the events, start the samplers."""
        c = self.config
        name = c.subscriber_name
        if "ALSpeechRecognition" in self.available:
            asr = "ALSpeechRecognition"
            await self.bridge.call(asr, "pause", True)
            if c.language:
                await self.bridge.call(asr, "setLanguage", c.language)
            await self.bridge.call(asr, "setVocabulary", list(c.asr_vocabulary), bool(c.asr_word_spotting))
            await self.bridge.call(asr, "subscribe", name)
            await self.bridge.call(asr, "pause", False)
            self._subscribed.append(asr)
        extractors = ["ALFaceDetection", "ALGazeAnalysis"]
        if c.emotion_source == "face_characteristics":
            extractors.append("ALFaceCharacteristics")
        if c.use_sound_detection:
            extractors.append("ALSoundDetection")
        for svc in [e for e in extractors if e in self.available]:
            await self.bridge.call(svc, "subscribe", name)
            self._subscribed.append(svc)
        handlers: dict[str, Callable[[Any], None]] = {
            "FaceDetected": self.on_face_detected,
            "GazeAnalysis/PersonStartsLookingAtRobot": self.on_starts_looking,
            "GazeAnalysis/PersonStopsLookingAtRobot": self.on_stops_looking,
            "SpeechDetected": self.on_speech_detected,
            "WordRecognized": self.on_word_recognized,
            "SoundDetected": self.on_sound_detected,
        }
        for key in EVENT_KEYS:
            await self.bridge.subscribe(key, handlers[key])
        self._spawn(self._loop_every(1.0 / c.gaze_rate_hz, self.sample_gaze), "naoqi-gaze-sampler")
        self._spawn(self._loop_every(1.0 / c.emotion_rate_hz, self.sample_emotion), "naoqi-emotion-sampler")
        if c.face_lost_after_s is not None:
            self._spawn(
                self._loop_every(min(0.5, c.face_lost_after_s / 2), self._face_watchdog),
                "naoqi-face-watchdog",
            )

    async def stop(self) -> None:
        """Stop the samplers and unsubscribe the extractors (best effort, bounded)."""
        self._stopping = True
        tasks: list[asyncio.Task[None]] = list(self._tasks)
        tasks += [t for t in (self._silence_task, self._end_task) if t is not None]
        for t in tasks:
            t.cancel()
        if tasks:
            _, pending = await asyncio.wait(tasks, timeout=STOP_TIMEOUT_S)
            for t in pending:
                log.warning("naoqi perception: %s did not stop", t.get_name())
        self._tasks.clear()
        if not self.bridge.connected:
            return
        await self.bridge.unsubscribe_all()
        for svc in reversed(self._subscribed):
            with contextlib.suppress(NaoqiError):
                await self.bridge.call(svc, "unsubscribe", self.config.subscriber_name, timeout_s=2.0)
        self._subscribed.clear()

    def _spawn(self, coro: Awaitable[None], name: str) -> None:
        task: asyncio.Task[None] = asyncio.ensure_future(coro)
        task.set_name(name)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _loop_every(self, period: float, step: Callable[[], Awaitable[None]]) -> None:
        """Run ``step`` every ``period`` clock seconds; errors are logged, the loop goes on."""
        while not self._stopping:
            await self.clock.sleep(period)
            if self.bridge.disconnected.is_set() or self._stopping:
                return
            try:
                await step()
            except NaoqiError as exc:
                if self.bridge.disconnected.is_set():
                    return  # the run reports the lost robot, once
                log.warning("naoqi perception: %s", exc)
            except Exception:  # noqa: BLE001 - a sampler must survive a malformed robot value
                log.exception("naoqi perception: %s failed", getattr(step, "__name__", "sampler"))

    def _publish(self, event: Event) -> None:
        self.bus.publish_nowait(event)

    # ------------------------------------------------------------------ the robot's own speech
    def robot_speech_started(self) -> None:
        """The robot starts speaking: its own voice must not count as the user's speech."""
        self.robot_speaking = True
        self._cancel_silence()

    def robot_speech_finished(self, *, question: bool) -> None:
        """The robot stopped; after a question, an answer is expected (silence ends it)."""
        self.robot_speaking = False
        if question:
            self._answer_pending = True
            self._answer_started = False

    # ------------------------------------------------------------------ faces
    def on_face_detected(self, value: Any) -> None:
        ids = mapping.parse_face_detected(value)
        now = self.clock.now()
        if ids:
            self._last_face = now
            if not self.face_present:
                self.face_present = True
                self.face_id = ids[0]
                self._publish(FaceFound(source=self.config.source, face_id=self.face_id))
        elif self.face_present:
            self._face_lost()

    def _face_lost(self) -> None:
        self.face_present = False
        self.looking = False
        self._publish(FaceLost(source=self.config.source, face_id=self.face_id))

    async def _face_watchdog(self) -> None:
        limit = self.config.face_lost_after_s
        if self.face_present and limit is not None and self.clock.now() - self._last_face > limit:
            self._face_lost()

    # ------------------------------------------------------------------ gaze
    def on_starts_looking(self, value: Any) -> None:
        self.looking = True
        with contextlib.suppress(TypeError, ValueError):
            self.person_id = int(value)

    def on_stops_looking(self, value: Any) -> None:
        self.looking = False
        with contextlib.suppress(TypeError, ValueError):
            self.person_id = int(value)

    async def _person(self) -> int | None:
        if self.person_id is None:
            with contextlib.suppress(NaoqiError):
                people = await self.bridge.call("ALMemory", "getData", "PeoplePerception/PeopleList")
                if isinstance(people, list | tuple) and people:
                    self.person_id = int(people[0])
        return self.person_id

    async def sample_gaze(self) -> None:
        if not self.face_present or "ALGazeAnalysis" not in self.available:
            return
        if self.looking:
            direction: str | None = "contact"
        else:
            pid = await self._person()
            if pid is None:
                return
            try:
                angles = await self.bridge.call(
                    "ALMemory", "getData", f"PeoplePerception/Person/{pid}/HeadAngles"
                )
            except NaoqiError:
                return  # the key does not exist (yet): no sample
            direction = mapping.gaze_direction(angles, self.config.gaze_angle_threshold)
        if direction is not None and self.face_present:
            self.samples["gaze"] += 1
            self._publish(GazeSample(source=self.config.source, direction=direction))

    # ------------------------------------------------------------------ emotion
    async def sample_emotion(self) -> None:
        if not self.face_present:
            return
        c = self.config
        if c.emotion_source == "mood":
            if "ALMood" not in self.available:
                return
            state = await self.bridge.call("ALMood", "currentPersonState")
            result = mapping.emotion_from_mood(state, c.emotion_min_confidence)
        else:
            if "ALFaceCharacteristics" not in self.available:
                return
            pid = await self._person()
            if pid is None:
                return
            try:
                scores = await self.bridge.call(
                    "ALMemory", "getData", f"PeoplePerception/Person/{pid}/ExpressionProperties"
                )
            except NaoqiError:
                return
            result = mapping.emotion_from_face(scores, c.emotion_min_confidence)
        if result is not None and self.face_present:
            self.samples["emotion"] += 1
            self._publish(EmotionSample(source=c.source, emotion=result[0], confidence=result[1]))

    # ------------------------------------------------------------------ speech and silence
    def on_speech_detected(self, value: Any) -> None:
        if self.robot_speaking:
            return
        now = self.clock.now()
        if bool(value):
            if not self.user_speaking:
                pending = self._end_task
                if pending is not None and not pending.done():  # the previous utterance first
                    pending.cancel()
                    self._flush_end(self._last_duration)
                self.user_speaking = True
                self._speech_start = now
                self._words = []
                self._answer_started = True
                self._cancel_silence()
                self._publish(SpeechStarted(source=self.config.source))
        elif self.user_speaking:
            self.user_speaking = False
            self._arm_silence()
            # ALMemory keys arrive on separate signals (no order between them) and a real ASR
            # raises WordRecognized after the speech ended: collect the words for a short grace
            # period, then publish the utterance
            duration = self._last_duration = round(now - self._speech_start, 3)
            self._end_task = asyncio.ensure_future(self._end_after_grace(duration))

    async def _end_after_grace(self, duration: float) -> None:
        await self.clock.sleep(self.config.asr_grace_s)
        self._flush_end(duration)

    def _flush_end(self, duration: float) -> None:
        text = " ".join(self._words)
        self._words = []
        self._end_task = None
        self._publish(SpeechEnded(source=self.config.source, duration=duration, text=text))

    def on_word_recognized(self, value: Any) -> None:
        if self.robot_speaking:
            return
        best = mapping.best_word(value, self.config.asr_min_confidence)
        if best is None:
            return
        # one WordRecognized is one recognition (the best of its hypotheses): the phrase heard in
        # one utterance, whose questions are counted one by one
        self._words.append(best[0])
        for question in mapping.questions_in(value[0]):
            self._publish(QuestionDetected(source=self.config.source, text=question))

    def on_sound_detected(self, value: Any) -> None:
        if self.robot_speaking or not isinstance(value, list | tuple):
            return
        for entry in value:
            try:
                kind = int(entry[1])
            except (TypeError, IndexError, ValueError):
                continue
            if kind == 1:
                self._sound_active = True
                if self._answer_pending:
                    self._answer_started = True
                self._cancel_silence()
            elif kind == 0:
                self._sound_active = False
                if not self.user_speaking:
                    self._arm_silence()

    def _cancel_silence(self) -> None:
        task, self._silence_task = self._silence_task, None
        if task is not None and not task.done():
            task.cancel()

    def _arm_silence(self) -> None:
        if not (self._answer_pending and self._answer_started) or self.user_speaking or self._sound_active:
            return
        self._cancel_silence()
        self._silence_task = asyncio.ensure_future(self._silence_after())

    async def _silence_after(self) -> None:
        s = self.config.silence_s
        await self.clock.sleep(s)
        if self.user_speaking or not self._answer_pending:
            return
        self._answer_pending = False
        self._publish(SilenceDetected(source=self.config.source, duration=s))

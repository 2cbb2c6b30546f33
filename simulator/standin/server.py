"""``StandInRobot``: stand-in NAOqi services over real libqi, driven by a person.

::

    robot = StandInRobot(SimulatedPersonDriver("talkative", seed=0), speed=10.0)
    url = robot.start("tcp://127.0.0.1:0")      # -> "tcp://127.0.0.1:41873"
    ...                                          # NaoqiRobot("naoqi+tcp://127.0.0.1:41873")
    robot.stop()

The robot-side cycle: the backend speaks a question (``ALAnimatedSpeech.say``), then raises
``AdaptiveHRI/QuestionAsked``; the stand-in infers the robot's expressive state from the calls it
received (volume, speed, the ``\\vct=\\`` tag of the question, body-language mode, breathing and
background movement, awareness and engagement mode), takes the adaptive action announced with
``AdaptiveHRI/AdaptiveAction`` since the previous question (None if none), asks the driver for
the timed reaction and plays it as ALMemory data and events (:func:`person.naoqi_effects`) in
real time divided by ``speed``. While the person's face is present, ``FaceDetected`` is raised
every ``face_period_s`` (scaled), as a camera would.

Fault switches: :meth:`stall` makes a named method block until :meth:`release` (for the
call-timeout test), :meth:`kill` closes the server session (connected clients see a
disconnection). A refused login cannot be staged: libqi-python 3.1.5 exposes no server-side
authentication (``Session.setAuthProviderFactory`` is C++ only) and ``listenStandalone`` on
``tcps://`` fails with "SSL certificates/key missing" because the server's certificate cannot be
set from Python (see docs/pepper.md, "What cannot be tested without hardware").
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from framework.interaction.expressive_state import PITCH_FACTOR, SPEECH_RATE_WPM, ExpressiveState
from framework.interaction.robot import speech_duration
from framework.robots.naoqi import mapping
from framework.robots.naoqi.bridge import import_qi
from simulator.standin.person import (
    PersonDriver,
    PersonState,
    TimedEvent,
    face_detected_value,
    naoqi_effects,
)

log = logging.getLogger("adaptive_hri.standin")

_VCT_RE = re.compile(r"\\vct=(\d+(?:\.\d+)?)\\")


@dataclass(frozen=True)
class Call:
    """One call the stand-in received."""

    service: str
    method: str
    args: tuple[Any, ...]
    t: float


@dataclass
class Services:
    """The hosted service objects, by role."""

    memory: Any = None
    tts: Any = None
    animated: Any = None
    motion: Any = None
    awareness: Any = None
    background: Any = None
    listening: Any = None
    all: dict[str, Any] = field(default_factory=dict)


class StandInRobot:
    """Hosts the stand-in services and plays the person's reactions (see module docs)."""

    def __init__(
        self,
        driver: PersonDriver,
        *,
        speed: float = 1.0,
        face_period_s: float = 0.5,
        record: str | Path | None = None,
        omit: tuple[str, ...] = (),
    ) -> None:
        if speed <= 0:
            raise ValueError("speed must be positive")
        self.driver = driver
        self.speed = float(speed)
        self.face_period_s = face_period_s
        self.omit = omit
        self.person = PersonState()
        self.services = Services()
        self.calls: list[Call] = []
        self.questions: list[tuple[str, ExpressiveState, str | None]] = []
        self.robot_events: list[tuple[str, Any]] = []
        self.last_body_language_mode = "contextual"
        self._record_path = Path(record) if record is not None else None
        self._record_file: Any = None
        self._lock = threading.Lock()
        self._calls_cv = threading.Condition(self._lock)
        self._stalled: dict[tuple[str, str], threading.Event] = {}
        self._pending_action: str | None = None
        self._last_spoken = ""
        self._answer_cancel: threading.Event | None = None
        self._stop = threading.Event()
        self._face_thread: threading.Thread | None = None
        self._answer_threads: list[threading.Thread] = []
        self._session: Any = None
        self._t0 = time.monotonic()
        self.url = ""

    # ------------------------------------------------------------------ lifecycle
    def start(self, listen: str = "tcp://127.0.0.1:0") -> str:
        """Listen on ``listen`` and register the services; returns the real endpoint URL."""
        qi = import_qi()
        import simulator.standin.services as svc  # imports qi

        if self._record_path is not None:
            self._record_file = self._record_path.open("a", encoding="utf-8")
        session = qi.Session()
        session.listenStandalone(listen)
        for cls in svc.SERVICE_CLASSES:
            if cls.NAME in self.omit:
                continue
            obj = cls(self)
            session.registerService(cls.NAME, obj)
            self.services.all[cls.NAME] = obj
        a = self.services.all
        self.services.memory = a.get("ALMemory")
        self.services.tts = a.get("ALTextToSpeech")
        self.services.animated = a.get("ALAnimatedSpeech")
        self.services.motion = a.get("ALMotion")
        self.services.awareness = a.get("ALBasicAwareness")
        self.services.background = a.get("ALBackgroundMovement")
        self.services.listening = a.get("ALListeningMovement")
        self._session = session
        self.url = str(session.endpoints()[0])
        return self.url

    def stop(self) -> None:
        """Stop playing and close the session (clients are disconnected)."""
        self._stop.set()
        self.release()
        if self._answer_cancel is not None:
            self._answer_cancel.set()
        # the face and answer threads call into libqi: let them end before the session closes
        for thread in [self._face_thread, *self._answer_threads]:
            if thread is not None and thread is not threading.current_thread():
                thread.join(5.0)
        self._answer_threads = []
        session, self._session = self._session, None
        if session is not None:
            try:
                session.close()
            except RuntimeError as exc:
                log.debug("stand-in close: %s", exc)
        if self._record_file is not None:
            self._record_file.close()
            self._record_file = None

    def kill(self) -> None:
        """Fault switch: drop every connection now (as if the robot died)."""
        self.stop()

    # ------------------------------------------------------------------ recording and faults
    def on_call(self, service: str, method: str, args: tuple[Any, ...]) -> None:
        """Every service method calls this first: record, then honour a stall."""
        call = Call(service, method, args, round(time.monotonic() - self._t0, 6))
        with self._calls_cv:
            self.calls.append(call)
            self._calls_cv.notify_all()
            stall = self._stalled.get((service, method))
            if self._record_file is not None:
                self._record_file.write(
                    json.dumps(
                        {"service": service, "method": method, "args": list(args), "t": call.t}, default=repr
                    )
                    + "\n"
                )
                self._record_file.flush()
        if stall is not None:
            stall.wait(120.0)

    def stall(self, service: str, method: str) -> None:
        """Fault switch: calls of ``service.method`` block until :meth:`release`."""
        with self._lock:
            self._stalled[(service, method)] = threading.Event()

    def release(self) -> None:
        """Unblock every stalled method."""
        with self._lock:
            stalled, self._stalled = self._stalled, {}
        for ev in stalled.values():
            ev.set()

    def calls_of(self, service: str, method: str | None = None) -> list[Call]:
        """The recorded calls of ``service`` (and ``method``)."""
        with self._lock:
            return [c for c in self.calls if c.service == service and (method is None or c.method == method)]

    def wait_for_call(self, service: str, method: str, timeout_s: float = 10.0, count: int = 1) -> bool:
        """Block until ``service.method`` was called ``count`` times (tests)."""
        deadline = time.monotonic() + timeout_s
        with self._calls_cv:
            while sum(1 for c in self.calls if c.service == service and c.method == method) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._calls_cv.wait(left)
        return True

    # ------------------------------------------------------------------ the robot's side
    def speech_seconds(self, text: str, speed_param: float) -> float:
        """How long the stand-in speaks ``text`` (the simulated Pepper's formula) at TTS speed."""
        wpm = SPEECH_RATE_WPM["normal"] * max(0.5, float(speed_param) / 100.0)
        return speech_duration(mapping.strip_tags(text), words_per_minute=wpm)

    def spoke(self, text: str) -> None:
        with self._lock:
            self._last_spoken = text

    def expressive_state(self) -> ExpressiveState:
        """The robot's expressive state as its calls so far make it (nearest levels)."""
        s = self.services
        volume = mapping.volume_level(s.tts.volume) if s.tts is not None else "normal"
        speed = mapping.speed_level(s.tts.params["speed"]) if s.tts is not None else "normal"
        m = _VCT_RE.search(self._last_spoken)
        pitch = "normal"
        if m:
            pitch = mapping.nearest_level(float(m.group(1)) / 100.0, PITCH_FACTOR)
        style = mapping.gesture_style_of_mode(self.last_body_language_mode)
        breath = s.motion.breath.get("Body", True) if s.motion is not None else True
        background = s.background.enabled if s.background is not None else True
        gaze = s.awareness.enabled if s.awareness is not None else True
        strategy = (
            mapping.strategy_of_engagement(s.awareness.engagement) if s.awareness is not None else "human"
        )
        return ExpressiveState(
            volume=volume,
            speech_rate=speed,
            pitch=pitch,
            gesture_style=style,
            movements=bool(breath and background),
            gaze=bool(gaze),
            gaze_strategy=strategy,
        )

    def on_robot_event(self, key: str, value: Any) -> None:
        """ALMemory.raiseEvent by the backend: the AdaptiveHRI/* announcements drive the person."""
        if not key.startswith("AdaptiveHRI/"):
            return
        with self._lock:
            self.robot_events.append((key, value))
        if key == "AdaptiveHRI/TalkStarted":
            talk, strategy = int(value[0]), str(value[1])
            with self._lock:
                self._pending_action = None
            self.driver.talk_started(talk, strategy)
        elif key == "AdaptiveHRI/AdaptiveAction":
            with self._lock:
                self._pending_action = str(value)
        elif key == "AdaptiveHRI/QuestionAsked":
            robot = self.expressive_state()
            with self._lock:
                action, self._pending_action = self._pending_action, None
                self.questions.append((str(value), robot, action))
            events = self.driver.react(str(value), robot, action)
            self._play(events)

    def extractor_subscribed(self, name: str) -> None:
        """The backend started an extractor: the face detector starts seeing the person."""
        if name == "ALFaceDetection" and self._face_thread is None:
            self._face_thread = threading.Thread(target=self._face_loop, name="standin-face", daemon=True)
            self._face_thread.start()

    def _face_loop(self) -> None:
        mem = self.services.memory
        mem.store("PeoplePerception/PeopleList", [17301])
        while not self._stop.wait(self.face_period_s / self.speed):
            if self.person.face_present and self._session is not None:
                try:
                    mem.emit("FaceDetected", face_detected_value(time.time()))
                except RuntimeError as exc:
                    log.debug("stand-in face loop: %s", exc)

    def _play(self, events: list[TimedEvent]) -> None:
        """Play the reaction in a thread of its own (a new question cancels the old answer)."""
        if self._answer_cancel is not None:
            self._answer_cancel.set()
        cancel = self._answer_cancel = threading.Event()
        ordered = sorted(events, key=lambda te: te[0])
        thread = threading.Thread(
            target=self._play_events, args=(ordered, cancel), name="standin-answer", daemon=True
        )
        self._answer_threads = [t for t in self._answer_threads if t.is_alive()] + [thread]
        thread.start()

    def _play_events(self, events: list[TimedEvent], cancel: threading.Event) -> None:
        mem = self.services.memory
        t0 = time.monotonic()
        for t, ev in events:
            delay = t0 + t / self.speed - time.monotonic()
            if delay > 0 and cancel.wait(delay):
                return
            if cancel.is_set() or self._session is None:
                return
            for effect in naoqi_effects(ev, self.person, time.time()):
                try:
                    if effect.op == "raise":
                        mem.emit(effect.key, effect.value)
                    else:
                        mem.store(effect.key, effect.value)
                except RuntimeError as exc:
                    log.debug("stand-in answer: %s", exc)

"""Stand-in NAOqi services: the methods the backend calls, with NAOqi's names and positional
signatures, hosted over real libqi by :class:`~simulator.standin.server.StandInRobot`.

Every call is recorded (service, method, arguments, time) and passes the fault switch (a stalled
method blocks until released). The services hold the robot state the backend reads back
(``getVolume``, ``getParameter``, ...) and, for the person driver, what the robot's expression
currently is. Only behaviour the backend relies on is modelled: ``say`` takes the speech's time
(scaled by the speed factor) and can be interrupted by ``stopAll``; ALMemory stores data and
raises events to ``subscriber(key).signal``.

libqi notes (found by experiment, qi 3.1.5): a service is an instance of a user-defined class;
its public methods are exposed (``@qi.nobind`` hides one); an object returned to the client
needs ``@qi.bind(qi.Object, ...)``; a signal is a ``qi.Signal`` attribute of an object; calls
are positional only; services run one call at a time unless the class is ``@qi.multiThreaded``
(all of these are, so a stalled method does not block the others).
"""

from __future__ import annotations

import threading
import time
from typing import Any, Protocol

import qi

from framework.robots.naoqi import mapping


class StandIn(Protocol):
    """What the services need of the stand-in robot (:class:`~simulator.standin.server.StandInRobot`)."""

    speed: float
    person: Any  # PersonState: what the robot's perception sees of the person
    services: Any  # the hosted services, by role
    last_body_language_mode: str

    def on_call(self, service: str, method: str, args: tuple[Any, ...]) -> None: ...
    def on_robot_event(self, key: str, value: Any) -> None: ...
    def extractor_subscribed(self, name: str) -> None: ...
    def speech_seconds(self, text: str, speed_param: float) -> float: ...
    def spoke(self, text: str) -> None: ...


class _Service:
    """Common part: recording, fault switch, access to the stand-in robot."""

    NAME = ""

    def __init__(self, robot: StandIn) -> None:
        self._robot = robot

    @qi.nobind
    def _enter(self, method: str, *args: Any) -> None:
        self._robot.on_call(self.NAME, method, args)


@qi.multiThreaded()
class MemorySubscriber:
    """What ``ALMemory.subscriber(key)`` returns: an object with a ``signal``."""

    def __init__(self) -> None:
        self.signal = qi.Signal("m")


@qi.multiThreaded()
class ALMemory(_Service):
    NAME = "ALMemory"

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self._lock = threading.Lock()
        self._data: dict[str, Any] = {}
        self._subs: dict[str, MemorySubscriber] = {}

    @qi.bind(qi.Object, [qi.String])
    def subscriber(self, key: str) -> MemorySubscriber:
        self._enter("subscriber", key)
        with self._lock:
            sub = self._subs.get(key)
            if sub is None:
                sub = self._subs[key] = MemorySubscriber()
        return sub

    def raiseEvent(self, key: str, value: Any) -> None:  # noqa: N802 - NAOqi name
        self._enter("raiseEvent", key, value)
        self._robot.on_robot_event(key, value)
        self.emit(key, value)

    def insertData(self, key: str, value: Any) -> None:  # noqa: N802
        self._enter("insertData", key, value)
        self.store(key, value)

    def getData(self, key: str) -> Any:  # noqa: N802
        self._enter("getData", key)
        with self._lock:
            if key not in self._data:
                raise RuntimeError(f"ALMemory::getData: no data for key {key!r}")
            return self._data[key]

    @qi.nobind
    def store(self, key: str, value: Any) -> None:
        """Set ``key`` (stand-in side, not recorded as a call)."""
        with self._lock:
            self._data[key] = value

    @qi.nobind
    def emit(self, key: str, value: Any) -> None:
        """Store ``value`` and raise event ``key`` to the subscribers (stand-in side)."""
        with self._lock:
            self._data[key] = value
            sub = self._subs.get(key)
        if sub is not None:
            sub.signal(value)


@qi.multiThreaded()
class ALTextToSpeech(_Service):
    NAME = "ALTextToSpeech"

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.volume = 0.7
        self.params: dict[str, float] = {
            "speed": 100.0,
            "pitchShift": 1.0,
            "doubleVoice": 0.0,
            "doubleVoiceLevel": 0.0,
            "doubleVoiceTimeShift": 0.0,
        }
        self.language = "English"
        self._stop = threading.Event()

    def say(self, text: str) -> None:
        self._enter("say", text)
        self.speak(text)

    def stopAll(self) -> None:  # noqa: N802
        self._enter("stopAll")
        self._stop.set()

    def setVolume(self, volume: float) -> None:  # noqa: N802
        self._enter("setVolume", volume)
        if not 0.0 <= float(volume) <= 1.0:
            raise RuntimeError("ALTextToSpeech::setVolume: volume must be between 0.0 and 1.0")
        self.volume = float(volume)

    def getVolume(self) -> float:  # noqa: N802
        self._enter("getVolume")
        return self.volume

    def setParameter(self, name: str, value: float) -> None:  # noqa: N802
        self._enter("setParameter", name, value)
        if name not in self.params:
            raise RuntimeError(f"ALTextToSpeech::setParameter: unknown parameter {name!r}")
        if name == "speed" and not 50.0 <= float(value) <= 400.0:
            raise RuntimeError("ALTextToSpeech::setParameter: speed must be in [50, 400]")
        self.params[name] = float(value)

    def getParameter(self, name: str) -> float:  # noqa: N802
        self._enter("getParameter", name)
        if name not in self.params:
            raise RuntimeError(f"ALTextToSpeech::getParameter: unknown parameter {name!r}")
        return self.params[name]

    def setLanguage(self, language: str) -> None:  # noqa: N802
        self._enter("setLanguage", language)
        self.language = language

    def getLanguage(self) -> str:  # noqa: N802
        self._enter("getLanguage")
        return self.language

    @qi.nobind
    def speak(self, text: str) -> None:
        """Take the speech's time (speed factor applied); ``stopAll`` interrupts."""
        self._stop.clear()
        seconds = self._robot.speech_seconds(text, self.params["speed"])
        self._robot.spoke(text)
        self._stop.wait(seconds / self._robot.speed)


@qi.multiThreaded()
class ALAnimatedSpeech(_Service):
    NAME = "ALAnimatedSpeech"

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.mode = "contextual"

    def say(self, text: str, configuration: Any) -> None:
        self._enter("say", text, configuration)
        mode = configuration.get("bodyLanguageMode") if isinstance(configuration, dict) else None
        if mode is not None and mode not in mapping.BODY_LANGUAGE_MODE.values():
            raise RuntimeError(f"ALAnimatedSpeech::say: unknown bodyLanguageMode {mode!r}")
        self._robot.last_body_language_mode = str(mode or self.mode)
        self._robot.services.tts.speak(text)

    def setBodyLanguageModeFromStr(self, mode: str) -> None:  # noqa: N802
        self._enter("setBodyLanguageModeFromStr", mode)
        if mode not in mapping.BODY_LANGUAGE_MODE.values():
            raise RuntimeError(f"ALAnimatedSpeech: unknown body language mode {mode!r}")
        self.mode = mode

    def getBodyLanguageModeToStr(self) -> str:  # noqa: N802
        self._enter("getBodyLanguageModeToStr")
        return self.mode

    def getBodyLanguageMode(self) -> int:  # noqa: N802
        self._enter("getBodyLanguageMode")
        return {v: k for k, v in mapping.BODY_LANGUAGE_MODE_INT.items()}[self.mode]


@qi.multiThreaded()
class ALAnimationPlayer(_Service):
    NAME = "ALAnimationPlayer"

    def run(self, name: str) -> None:
        self._enter("run", name)
        if not name.startswith("animations/"):
            raise RuntimeError(f"ALAnimationPlayer::run: no animation {name!r}")
        time.sleep(1.0 / self._robot.speed)

    def runTag(self, tag: str) -> None:  # noqa: N802
        self._enter("runTag", tag)
        time.sleep(1.0 / self._robot.speed)


@qi.multiThreaded()
class ALMotion(_Service):
    NAME = "ALMotion"

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.breath: dict[str, bool] = {"Body": True}
        self.angles: dict[str, float] = {"HeadYaw": 0.0, "HeadPitch": 0.0}

    def setBreathEnabled(self, chain: str, enabled: bool) -> None:  # noqa: N802
        self._enter("setBreathEnabled", chain, enabled)
        self.breath[chain] = bool(enabled)

    def getBreathEnabled(self, chain: str) -> bool:  # noqa: N802
        self._enter("getBreathEnabled", chain)
        return self.breath.get(chain, False)

    def setAngles(self, names: Any, angles: Any, fraction_max_speed: float) -> None:  # noqa: N802
        self._enter("setAngles", names, angles, fraction_max_speed)
        for n, a in zip(list(names), list(angles), strict=True):
            self.angles[str(n)] = float(a)


@qi.multiThreaded()
class _Ability(_Service):
    """An autonomous ability with ``setEnabled`` / ``isEnabled`` (ALBackgroundMovement, ...)."""

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.enabled = True

    def setEnabled(self, enabled: bool) -> None:  # noqa: N802
        self._enter("setEnabled", enabled)
        self.enabled = bool(enabled)

    def isEnabled(self) -> bool:  # noqa: N802
        self._enter("isEnabled")
        return self.enabled


@qi.multiThreaded()
class ALBackgroundMovement(_Ability):
    NAME = "ALBackgroundMovement"


@qi.multiThreaded()
class ALListeningMovement(_Ability):
    NAME = "ALListeningMovement"


@qi.multiThreaded()
class ALBasicAwareness(_Ability):
    NAME = "ALBasicAwareness"

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.engagement = "Unengaged"
        self.tracking = "BodyRotation"
        self.paused = False

    def setEngagementMode(self, mode: str) -> None:  # noqa: N802
        self._enter("setEngagementMode", mode)
        if mode not in ("Unengaged", "FullyEngaged", "SemiEngaged"):
            raise RuntimeError(f"ALBasicAwareness: unknown engagement mode {mode!r}")
        self.engagement = mode

    def getEngagementMode(self) -> str:  # noqa: N802
        self._enter("getEngagementMode")
        return self.engagement

    def setTrackingMode(self, mode: str) -> None:  # noqa: N802
        self._enter("setTrackingMode", mode)
        if mode not in ("Head", "BodyRotation", "WholeBody", "MoveContextually"):
            raise RuntimeError(f"ALBasicAwareness: unknown tracking mode {mode!r}")
        self.tracking = mode

    def getTrackingMode(self) -> str:  # noqa: N802
        self._enter("getTrackingMode")
        return self.tracking

    def pauseAwareness(self) -> None:  # noqa: N802
        self._enter("pauseAwareness")
        self.paused = True

    def resumeAwareness(self) -> None:  # noqa: N802
        self._enter("resumeAwareness")
        self.paused = False


@qi.multiThreaded()
class ALTracker(_Service):
    NAME = "ALTracker"

    def registerTarget(self, target: str, param: Any) -> None:  # noqa: N802
        self._enter("registerTarget", target, param)

    def track(self, target: str) -> None:
        self._enter("track", target)

    def stopTracker(self) -> None:  # noqa: N802
        self._enter("stopTracker")

    def unregisterAllTargets(self) -> None:  # noqa: N802
        self._enter("unregisterAllTargets")


@qi.multiThreaded()
class _Extractor(_Service):
    """An extractor the backend subscribes to (ALFaceDetection, ALGazeAnalysis, ...)."""

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.subscribers: set[str] = set()

    def subscribe(self, name: str) -> None:
        self._enter("subscribe", name)
        self.subscribers.add(name)
        self._robot.extractor_subscribed(self.NAME)

    def unsubscribe(self, name: str) -> None:
        self._enter("unsubscribe", name)
        self.subscribers.discard(name)


@qi.multiThreaded()
class ALFaceDetection(_Extractor):
    NAME = "ALFaceDetection"


@qi.multiThreaded()
class ALGazeAnalysis(_Extractor):
    NAME = "ALGazeAnalysis"


@qi.multiThreaded()
class ALFaceCharacteristics(_Extractor):
    NAME = "ALFaceCharacteristics"


@qi.multiThreaded()
class ALSoundDetection(_Extractor):
    NAME = "ALSoundDetection"


@qi.multiThreaded()
class ALSpeechRecognition(_Extractor):
    NAME = "ALSpeechRecognition"

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.vocabulary: list[str] = []
        self.word_spotting = False
        self.language = "English"
        self.paused = False

    def setVocabulary(self, vocabulary: Any, enable_word_spotting: bool) -> None:  # noqa: N802
        self._enter("setVocabulary", vocabulary, enable_word_spotting)
        self.vocabulary = [str(v) for v in vocabulary]
        self.word_spotting = bool(enable_word_spotting)

    def setLanguage(self, language: str) -> None:  # noqa: N802
        self._enter("setLanguage", language)
        self.language = language

    def pause(self, paused: bool) -> None:
        self._enter("pause", paused)
        self.paused = bool(paused)


@qi.multiThreaded()
class ALMood(_Service):
    NAME = "ALMood"

    def currentPersonState(self) -> Any:  # noqa: N802
        self._enter("currentPersonState")
        return self._robot.person.mood


@qi.multiThreaded()
class ALAudioDevice(_Service):
    NAME = "ALAudioDevice"

    def __init__(self, robot: StandIn) -> None:
        super().__init__(robot)
        self.output_volume = 60

    def getOutputVolume(self) -> int:  # noqa: N802
        self._enter("getOutputVolume")
        return self.output_volume

    def setOutputVolume(self, volume: int) -> None:  # noqa: N802
        self._enter("setOutputVolume", volume)
        self.output_volume = int(volume)


SERVICE_CLASSES: tuple[type[_Service], ...] = (
    ALMemory,
    ALTextToSpeech,
    ALAnimatedSpeech,
    ALAnimationPlayer,
    ALMotion,
    ALBackgroundMovement,
    ALListeningMovement,
    ALBasicAwareness,
    ALTracker,
    ALFaceDetection,
    ALGazeAnalysis,
    ALFaceCharacteristics,
    ALSoundDetection,
    ALSpeechRecognition,
    ALMood,
    ALAudioDevice,
)

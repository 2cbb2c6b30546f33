"""``NaoqiRobot``: the framework's robot backend for a Pepper running NAOqi.

Construction touches no network (a script can be loaded, validated and planned without a
robot); :meth:`NaoqiRobot.setup` connects, checks the services, reads the expressive state back
from the robot, starts perception and publishes ``RobotStateChanged(cause="robot_readback")``.

What each call does on the robot is in ``docs/pepper.md``; in short:

* ``say`` -> ``ALAnimatedSpeech.say("\\vct=P\\ TEXT", {"bodyLanguageMode": MODE})``, TEXT without its own
  NAOqi markup (:func:`~framework.robots.naoqi.mapping.speakable`) (or
  ``ALTextToSpeech.say``), ``RobotSpeechStarted`` / ``RobotSpeechFinished`` around it; after a
  question the answer is listened for until ``SilenceDetected``;
* ``set_state`` / ``apply_adaptive`` -> ``setVolume``, ``setParameter("speed")``,
  ``setBodyLanguageModeFromStr``, ``setBreathEnabled`` + ``ALBackgroundMovement`` /
  ``ALListeningMovement.setEnabled``, ``ALBasicAwareness`` (see :mod:`framework.robots.naoqi.gaze`);
  only the parts that change are sent;
* ``gesture`` -> ``ALAnimationPlayer.run(path)`` with the style's animation (``runTag(name)`` for
  names not in the table);
* ``look_at`` -> ``ALMotion.setAngles(["HeadYaw", "HeadPitch"], [yaw, pitch], speed)``;
* ``stop`` -> ``ALTextToSpeech.stopAll()`` and the end of the backend's own gaze movements;
  ``shutdown`` stops, unsubscribes and restores what it changed;
* a dropped connection publishes an ``ErrorEvent`` and reports the robot lost
  (:meth:`~framework.interaction.robot.RobotBackend.on_lost`): the session ends the run.

With ``announce_events`` the backend also raises three ALMemory events of its own -
``AdaptiveHRI/TalkStarted`` ``[talk, strategy]``, ``AdaptiveHRI/AdaptiveAction`` ``name`` and
``AdaptiveHRI/QuestionAsked`` ``text`` (after the question was spoken) - harmless on a real
robot (other robot-side programs may listen to them) and what the stand-in's simulated person
needs to know which utterance is a question and which action was applied.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

from framework.core.bus import EventBus
from framework.core.clock import Clock
from framework.core.events import (
    ActionExecuted,
    ErrorEvent,
    HeadMoved,
    LogMessage,
    RobotSpeechFinished,
    RobotSpeechStarted,
    RobotStateChanged,
)
from framework.core.registry import REQUIRED
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.robot import RobotBackend, speech_duration
from framework.robots.naoqi import mapping
from framework.robots.naoqi.bridge import QiBridge, import_qi
from framework.robots.naoqi.config import SERVICE_PURPOSE, NaoqiConfig
from framework.robots.naoqi.errors import NaoqiError, RobotCallError, RobotDisconnected, ServiceMissing
from framework.robots.naoqi.gaze import GazeController, clamp_head
from framework.robots.naoqi.perception import NaoqiPerception
from framework.robots.naoqi.url import RobotUrl, parse_robot_url

log = logging.getLogger("adaptive_hri.naoqi")

#: Custom ALMemory events raised by the backend (see module docs).
EVENT_TALK_STARTED = "AdaptiveHRI/TalkStarted"
EVENT_ADAPTIVE_ACTION = "AdaptiveHRI/AdaptiveAction"
EVENT_QUESTION_ASKED = "AdaptiveHRI/QuestionAsked"


@dataclasses.dataclass
class RobotSnapshot:
    """The robot's settings read at start (restored at shutdown)."""

    volume: float | None = None
    speed: float | None = None
    pitch_shift: float | None = None
    body_language_mode: str | None = None
    breath: bool | None = None
    background_movement: bool | None = None
    listening_movement: bool | None = None
    awareness: bool | None = None
    engagement_mode: str | None = None
    output_volume: int | None = None


class NaoqiRobot(RobotBackend):
    """A Pepper (or NAO) driven over libqi; see the module docs."""

    name = "naoqi-pepper"

    def __init__(
        self, url: str | RobotUrl, config: NaoqiConfig | None = None, *, password_file: str | None = None
    ) -> None:
        super().__init__()
        self.url = url if isinstance(url, RobotUrl) else parse_robot_url(url, password_file=password_file)
        self.config = config or NaoqiConfig()
        self.robot_id = self.config.robot_id
        self.bridge = QiBridge(call_timeout_s=self.config.call_timeout_s)
        self.available: frozenset[str] = frozenset()
        self.snapshot = RobotSnapshot()
        self.perception: NaoqiPerception | None = None
        self.gaze: GazeController | None = None
        self._say_lock = asyncio.Lock()

    # ------------------------------------------------------------------ lifecycle
    @property
    def disconnected(self) -> asyncio.Event:
        """Set when the connection to the robot drops (the run then ends: no reconnection)."""
        return self.bridge.disconnected

    async def setup(self, bus: EventBus, clock: Clock) -> None:
        """Connect, check services, read the state back, start perception."""
        await super().setup(bus, clock)
        c = self.config
        await self.bridge.connect(self.url, timeout_s=c.connect_timeout_s)
        self.bridge.on_disconnect(self._on_disconnect)
        names = set(await self.bridge.service_names())
        missing = [s for s in c.required_services() if s not in names]
        if missing:
            await self.bridge.close()
            what = "; ".join(f"{s} ({SERVICE_PURPOSE.get(s, 'used by the backend')})" for s in missing)
            raise ServiceMissing(
                f"the robot at {self.url.address} lacks NAOqi service"
                f"{'s' if len(missing) > 1 else ''} {what}",
                tuple(missing),
            )
        self.available = frozenset(s for s in c.used_services() if s in names)
        try:
            await self._read_back()
            if c.language and "ALTextToSpeech" in self.available:
                await self.bridge.call("ALTextToSpeech", "setLanguage", c.language)
            self.gaze = GazeController(self.bridge, clock, c)
            self.perception = NaoqiPerception(self.bridge, bus, clock, c, self.available)
            await self.perception.start()
        except BaseException:
            await self.shutdown()
            raise
        await bus.publish(
            RobotStateChanged(robot=self.robot_id, state=self.state.to_dict(), cause="robot_readback")
        )
        snap = self.snapshot
        bus.publish_nowait(
            LogMessage(
                message=(
                    f"naoqi: connected to {self.url} ({len(self.available)} services); read back volume "
                    f"{snap.volume}, speed {snap.speed}, pitchShift {snap.pitch_shift}, body language "
                    f"{snap.body_language_mode}, awareness {snap.awareness} ({snap.engagement_mode}), system "
                    f"volume {snap.output_volume}"
                )
            )
        )

    async def _try(self, service: str, method: str, *args: Any) -> Any:
        """A read-back call that may fail on some NAOqi versions (None then, logged)."""
        if service not in self.available:
            return None
        try:
            return await self.bridge.call(service, method, *args)
        except RobotCallError as exc:
            log.warning("naoqi read-back: %s", exc)
            return None

    async def _read_back(self) -> None:
        """Read the expressive state from the robot (nearest levels) into ``self.state``."""
        s = self.snapshot
        tts = "ALTextToSpeech"
        s.volume = _float(await self._try(tts, "getVolume"))
        s.speed = _float(await self._try(tts, "getParameter", "speed"))
        s.pitch_shift = _float(await self._try(tts, "getParameter", "pitchShift"))
        mode = await self._try("ALAnimatedSpeech", "getBodyLanguageModeToStr")
        if mode is None:
            mode_int = await self._try("ALAnimatedSpeech", "getBodyLanguageMode")
            mode = mapping.BODY_LANGUAGE_MODE_INT.get(int(mode_int)) if mode_int is not None else None
        s.body_language_mode = str(mode) if mode is not None else None
        s.breath = _bool(await self._try("ALMotion", "getBreathEnabled", "Body"))
        s.background_movement = _bool(await self._try("ALBackgroundMovement", "isEnabled"))
        s.listening_movement = _bool(await self._try("ALListeningMovement", "isEnabled"))
        s.awareness = _bool(await self._try("ALBasicAwareness", "isEnabled"))
        em = await self._try("ALBasicAwareness", "getEngagementMode")
        s.engagement_mode = str(em) if em is not None else None
        ov = await self._try("ALAudioDevice", "getOutputVolume")
        s.output_volume = int(ov) if ov is not None else None
        d = ExpressiveState()
        self.state = ExpressiveState(
            volume=mapping.volume_level(s.volume) if s.volume is not None else d.volume,
            speech_rate=mapping.speed_level(s.speed) if s.speed is not None else d.speech_rate,
            pitch=mapping.pitch_level(s.pitch_shift) if s.pitch_shift is not None else d.pitch,
            gesture_style=(
                mapping.gesture_style_of_mode(s.body_language_mode)
                if s.body_language_mode is not None
                else d.gesture_style
            ),
            movements=bool(s.breath or s.background_movement) if s.breath is not None else d.movements,
            gaze=s.awareness if s.awareness is not None else d.gaze,
            gaze_strategy=(
                mapping.strategy_of_engagement(s.engagement_mode)
                if s.engagement_mode is not None
                else d.gaze_strategy
            ),
        )

    def _on_disconnect(self, reason: str) -> None:
        err = RobotDisconnected(f"lost the connection to the robot at {self.url.address} ({reason})")
        if self.bus is not None:
            self.bus.publish_nowait(ErrorEvent(source=f"{self.robot_id}:naoqi", message=str(err)))
        self._report_lost(err)

    async def shutdown(self) -> None:
        """Stop speaking, stop perception and gaze, restore the robot's settings, disconnect."""
        await self.stop()
        if self.perception is not None:
            with contextlib.suppress(NaoqiError):
                await self.perception.stop()
        if self.gaze is not None:
            await self.gaze.stop()
        if self.bridge.connected and self.config.restore_on_shutdown:
            await self._restore()
        await self.bridge.close()

    async def _restore(self) -> None:
        s = self.snapshot
        steps: list[tuple[str, str, tuple[Any, ...]]] = []
        if s.volume is not None:
            volume = s.volume if s.volume <= 1.0 else s.volume / 100.0
            steps.append(("ALTextToSpeech", "setVolume", (volume,)))
        if s.speed is not None:
            steps.append(("ALTextToSpeech", "setParameter", ("speed", s.speed)))
        if s.body_language_mode is not None:
            steps.append(("ALAnimatedSpeech", "setBodyLanguageModeFromStr", (s.body_language_mode,)))
        if s.breath is not None:
            steps.append(("ALMotion", "setBreathEnabled", ("Body", s.breath)))
        if s.background_movement is not None:
            steps.append(("ALBackgroundMovement", "setEnabled", (s.background_movement,)))
        if s.listening_movement is not None:
            steps.append(("ALListeningMovement", "setEnabled", (s.listening_movement,)))
        if s.engagement_mode is not None:
            steps.append(("ALBasicAwareness", "setEngagementMode", (s.engagement_mode,)))
        if s.awareness is not None:
            steps.append(("ALBasicAwareness", "setEnabled", (s.awareness,)))
        for service, method, args in steps:
            if service in self.available:
                with contextlib.suppress(NaoqiError):
                    await self.bridge.call(service, method, *args, timeout_s=2.0)

    # ------------------------------------------------------------------ helpers
    def _require(self) -> tuple[EventBus, Clock, NaoqiPerception, GazeController]:
        if self.bus is None or self.clock is None or self.perception is None or self.gaze is None:
            raise RuntimeError("NaoqiRobot.setup(bus, clock) must be called first")
        if self.bridge.disconnected.is_set():
            raise RobotDisconnected(
                f"lost the connection to the robot at {self.url.address} ({self.bridge.disconnect_reason})"
            )
        return self.bus, self.clock, self.perception, self.gaze

    async def _announce(self, key: str, value: Any) -> None:
        if self.config.announce_events:
            await self.bridge.call("ALMemory", "raiseEvent", key, value)

    # ------------------------------------------------------------------ speech
    async def say(self, text: str, *, question: bool = False) -> float:
        """Speak ``text`` on the robot; returns the measured duration (clock seconds)."""
        bus, clock, perception, _ = self._require()
        c = self.config
        est = speech_duration(text, self.state.speech_rate)
        body = f"{mapping.pitch_tag(self.state.pitch)} {mapping.speakable(text)}"  # no markup of theirs
        timeout = c.say_timeout_factor * est + c.say_timeout_margin_s
        async with self._say_lock:
            await bus.publish(
                RobotSpeechStarted(robot=self.robot_id, text=text, duration=round(est, 6), question=question)
            )
            perception.robot_speech_started()
            t0 = clock.now()
            try:
                if c.animated_speech:
                    mode = mapping.BODY_LANGUAGE_MODE[self.state.gesture_style]
                    await self.bridge.call(
                        "ALAnimatedSpeech", "say", body, {"bodyLanguageMode": mode}, timeout_s=timeout
                    )
                else:
                    await self.bridge.call("ALTextToSpeech", "say", body, timeout_s=timeout)
            except asyncio.CancelledError:
                perception.robot_speech_finished(question=False)
                with contextlib.suppress(NaoqiError):
                    await self._stop_speech()
                raise
            except BaseException:
                perception.robot_speech_finished(question=False)
                raise
            duration = clock.now() - t0
            perception.robot_speech_finished(question=question)
            await bus.publish(RobotSpeechFinished(robot=self.robot_id, text=text))
            if question:
                await self._announce(EVENT_QUESTION_ASKED, text)
        return duration

    async def stop(self) -> None:
        """Stop at once (Ctrl-C, an operator's stop): the robot's speech (``ALTextToSpeech.stopAll``:
        "stops the current and all the pending tasks immediately") and the backend's own gaze
        movements. Never raises; a lost robot has nothing to stop."""
        if self.gaze is not None:
            await self.gaze.stop()
        if self.bridge.connected:
            with contextlib.suppress(NaoqiError):
                await self._stop_speech()

    async def _stop_speech(self) -> None:
        await self.bridge.call("ALTextToSpeech", "stopAll", timeout_s=2.0)

    async def gesture(self, name: str) -> None:
        """Play gesture ``name`` in the current gesture style (ALAnimationPlayer)."""
        bus, _, _, _ = self._require()
        style = self.state.gesture_style
        table = self.config.gestures.get(name)
        path = table[("calm", "normal", "vivid").index(style)] if table else None
        await bus.publish(
            ActionExecuted(
                robot=self.robot_id,
                name="gesture",
                params={"name": name, "style": style, "animation": path or f"tag:{name}"},
            )
        )
        t = self.config.gesture_timeout_s
        if path is not None:
            try:
                await self.bridge.call("ALAnimationPlayer", "run", path, timeout_s=t)
                return
            except RobotCallError as exc:
                log.warning("naoqi: animation %s failed (%s); trying the tag %r", path, exc, name)
        await self.bridge.call("ALAnimationPlayer", "runTag", name, timeout_s=t)

    # ------------------------------------------------------------------ expressive state
    async def set_state(self, state: ExpressiveState, *, cause: str = "") -> None:
        """Render ``state`` on the robot (only what changed) and announce it."""
        await self._render(state, cause=cause, force=False)

    async def _render(self, state: ExpressiveState, *, cause: str, force: bool) -> None:
        """Send the calls that make the robot show ``state``; ``force`` sends all of them."""
        bus, _, _, gaze = self._require()
        old = self.state
        c = self.config
        tts = "ALTextToSpeech"
        if force or state.volume != old.volume:
            await self.bridge.call(
                tts, "setVolume", mapping.volume_value(state.volume, c.min_volume, c.max_volume)
            )
        if force or state.speech_rate != old.speech_rate:
            await self.bridge.call(tts, "setParameter", "speed", mapping.speed_value(state.speech_rate))
        if (force or state.gesture_style != old.gesture_style) and "ALAnimatedSpeech" in self.available:
            await self.bridge.call(
                "ALAnimatedSpeech",
                "setBodyLanguageModeFromStr",
                mapping.BODY_LANGUAGE_MODE[state.gesture_style],
            )
        if force or state.movements != old.movements:
            await self.bridge.call("ALMotion", "setBreathEnabled", "Body", state.movements)
            for svc in ("ALBackgroundMovement", "ALListeningMovement"):
                if svc in self.available:
                    await self.bridge.call(svc, "setEnabled", state.movements)
        # pitch needs no call: the \vct=\ tag of every utterance renders it
        if force:
            gaze.enabled = gaze.strategy = None
        await gaze.apply(state.gaze, state.gaze_strategy)
        self.state = state
        await bus.publish(RobotStateChanged(robot=self.robot_id, state=state.to_dict(), cause=cause))

    async def apply_adaptive(self, action: str) -> ExpressiveState:
        """Apply one of the 14 adaptive actions within bounds; returns the new state."""
        bus, _, _, _ = self._require()
        new = self.state.apply(action)  # ValueError for an unknown action, before anything is sent
        await bus.publish(ActionExecuted(robot=self.robot_id, name=action, adaptive=True))
        await self._announce(EVENT_ADAPTIVE_ACTION, action)
        await self.set_state(new, cause=action)
        return new

    async def start_talk(self, talk: int, gaze_strategy: str) -> None:
        """A new talk with the same person: reset the expressive state (framework defaults)."""
        self._require()
        await self._announce(EVENT_TALK_STARTED, [int(talk), gaze_strategy])
        await self._render(ExpressiveState(gaze_strategy=gaze_strategy), cause="talk_start", force=True)

    async def look_at(self, yaw: float, pitch: float) -> None:
        """Turn the head to (yaw, pitch) radians (awareness is paused so it does not fight back)."""
        bus, _, _, gaze = self._require()
        y, p = clamp_head(yaw, pitch)
        if gaze.enabled:
            await self.bridge.call("ALBasicAwareness", "pauseAwareness")
        await self.bridge.call(
            "ALMotion", "setAngles", ["HeadYaw", "HeadPitch"], [y, p], float(self.config.head_speed)
        )
        await bus.publish(HeadMoved(robot=self.robot_id, yaw=y, pitch=p))


def _float(v: Any) -> float | None:
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None


def _bool(v: Any) -> bool | None:
    return None if v is None else bool(v)


class NaoqiRobotFactory:
    """Builds a :class:`NaoqiRobot` from its robot URL and options: the ``naoqi``, ``naoqi+tcp`` and
    ``naoqi+tcps`` entries of :data:`~framework.interaction.robot.ROBOTS`.

    The options are :class:`~framework.robots.naoqi.config.NaoqiConfig`'s fields (``max_volume``,
    ``language``, ``emotion_source``, ...). ``qi`` is imported here, so a machine without it
    fails at once with one line, before anything else of the run starts.
    """

    defaults: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {"url": REQUIRED, "password_file": None, **NaoqiConfig.option_defaults()}
    )

    def __call__(self, url: str, password_file: str | None = None, **options: Any) -> NaoqiRobot:
        robot_url = parse_robot_url(url, password_file=password_file)  # the user's input first
        config = NaoqiConfig.from_options(options)
        import_qi()
        return NaoqiRobot(robot_url, config)


naoqi_robot = NaoqiRobotFactory()

"""The robot backend interface: what actions drive.

:class:`RobotBackend` is implemented by the simulated Pepper, a real robot, or a test double.
A backend is constructed without touching any hardware; :meth:`RobotBackend.setup` connects it
(py_trees' construction / setup split), so a script can be loaded, validated and planned
without a robot.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING

from framework.core.registry import Registry
from framework.interaction.expressive_state import SPEECH_RATE_WPM, ExpressiveState

if TYPE_CHECKING:
    from framework.core.bus import EventBus
    from framework.core.clock import Clock

log = logging.getLogger("adaptive_hri.robot")

#: Robot backends for hardware, by the scheme of their robot URL (``naoqi``, ``naoqi+tcp``, ...):
#: each entry builds a :class:`RobotBackend` from ``url`` and its options
#: (:meth:`~framework.core.registry.Registry.build`); third-party backends declare entry points
#: in the same group. The simulated Pepper is not here: it comes with the simulated user.
ROBOTS: Registry[Callable[..., RobotBackend]] = Registry("robot backend", "adaptive_hri.robots")

#: Shortest utterance, seconds (a one-word "Hello." still takes a moment).
MIN_SPEECH_S = 0.4
#: Pause after each sentence-ending punctuation mark, seconds.
SENTENCE_PAUSE_S = 0.25


def speech_duration(
    text: str, speech_rate: str = "normal", *, words_per_minute: float | None = None
) -> float:
    """Seconds a robot needs to say ``text`` at a speech-rate level (or at ``words_per_minute``)."""
    words = len(text.split())
    pauses = sum(text.count(c) for c in ".?!")
    wpm = SPEECH_RATE_WPM[speech_rate] if words_per_minute is None else words_per_minute
    return max(MIN_SPEECH_S, words * 60.0 / wpm + pauses * SENTENCE_PAUSE_S)


class RobotBackend(ABC):
    """What actions drive: a simulated Pepper, a real robot, or a test double.

    Only what a physical robot can do: speak, gesture, change its expressive state (volume,
    speech rate, pitch, gesture style, movements, gaze, gaze strategy), turn its head, stop.
    Implementations publish the robot's own events (speech started/finished, actions, state
    changes) on the bus; a robot with sensors also publishes perception events (a perception
    source of its own). All waiting goes through ``self.clock``.
    """

    name: str = "robot"

    def __init__(self) -> None:
        self.state = ExpressiveState()
        self.bus: EventBus | None = None
        self.clock: Clock | None = None
        self._lost_listeners: list[Callable[[Exception], None]] = []

    async def setup(self, bus: EventBus, clock: Clock) -> None:
        """Connect to the robot (or start the simulation); called once before a run."""
        self.bus = bus
        self.clock = clock

    async def shutdown(self) -> None:  # noqa: B027 - optional hook
        """Release the robot; called once after a run, also after errors."""

    async def stop(self) -> None:  # noqa: B027 - optional hook
        """Stop speaking and moving at once (Ctrl-C, an operator's stop)."""

    async def start_talk(self, talk: int, gaze_strategy: str) -> None:
        """A new talk with the same person begins: back to the default expressive state, with
        ``gaze_strategy``."""
        await self.set_state(ExpressiveState(gaze_strategy=gaze_strategy), cause="talk_start")

    def on_lost(self, listener: Callable[[Exception], None]) -> None:
        """Call ``listener(error)`` (on the event loop) if the robot is lost while a run goes on
        (e.g. its connection dropped); a simulated robot never is."""
        self._lost_listeners.append(listener)

    def _report_lost(self, error: Exception) -> None:
        """For implementations: the robot is gone; tell the listeners (once per loss)."""
        for listener in list(self._lost_listeners):
            try:
                listener(error)
            except Exception:  # noqa: BLE001 - a listener must not break the others
                log.exception("robot-lost listener failed")

    @abstractmethod
    async def say(self, text: str, *, question: bool = False) -> float:
        """Speak ``text`` and return when done; returns the speech duration in seconds.

        ``question=True`` marks a question to the user (announced with the robot's speech
        events, so whoever answers knows it was asked).
        """

    @abstractmethod
    async def gesture(self, name: str) -> None:
        """Play a gesture / animation by name (styled by ``state.gesture_style``)."""

    async def set_state(self, state: ExpressiveState, *, cause: str = "") -> None:
        """Change the expressive state (volume, rate, pitch, ...) and announce it."""
        self.state = state

    async def apply_adaptive(self, action: str) -> ExpressiveState:
        """Apply one of :data:`ADAPTIVE_ACTIONS` within bounds; returns the new state."""
        new = self.state.apply(action)
        await self.set_state(new, cause=action)
        return new

    async def look_at(self, yaw: float, pitch: float) -> None:  # noqa: B027
        """Turn the head (used by face tracking)."""

"""What is true of the person in front of the robot right now, as perception reports it.

:class:`WorldState` follows the perception events of a run from its start: whether a face is
present, whether the user is speaking, the last emotion and gaze direction, and the event that
last made each *state* true. A script therefore sees the world as it is when it starts, not only
what changes after its first step: the user's face found before the activity started counts
(``perception.face_present``), and a ``wait_for`` on a state that already holds returns at once
(:meth:`WorldState.holding`).

Between talks the state keeps a plain queue subscription of its own (:meth:`attach`); a
planner takes it over for a talk (:meth:`take_over`: it catches up on what was queued, then the
planner feeds it every message in the order the planner sees them, so a handler's ``when``
condition sees the state of the event it is checking) and hands it back (:meth:`hand_back`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from framework.core.bus import EventBus, Subscription
from framework.core.events import (
    EmotionSample,
    FaceFound,
    FaceLost,
    GazeSample,
    Message,
    SpeechEnded,
    SpeechStarted,
)

#: The DSL event names that describe a state, and the state each one makes true.
STATE_EVENTS: dict[str, tuple[str, bool]] = {
    "face_found": ("face_present", True),
    "face_lost": ("face_present", False),
    "speech_started": ("user_speaking", True),
    "speech_ended": ("user_speaking", False),
}


@dataclass
class WorldState:
    """The perceived state of the person (see the module docs)."""

    face_present: bool = False
    user_speaking: bool = False
    last_emotion: str = ""
    last_gaze: str = ""
    #: The message that last set each state (``face_present`` / ``user_speaking``).
    since: dict[str, Message] = field(default_factory=dict)
    _bus: EventBus | None = field(default=None, repr=False)
    _sub: Subscription | None = field(default=None, repr=False)

    def attach(self, bus: EventBus) -> None:
        """Queue ``perception/#`` on ``bus`` from now on (read when a planner takes over)."""
        self._bus = bus
        self._sub = bus.subscribe("perception/#", name="world-state", maxsize=100_000)

    def take_over(self) -> None:
        """A planner feeds the state from now on: apply what was queued, stop queueing."""
        if self._sub is None:
            return
        while (msg := self._sub.get_nowait()) is not None:
            self.feed(msg)
        self._sub.close()
        self._sub = None

    def hand_back(self) -> None:
        """The planner is done: queue again until the next one takes over."""
        if self._bus is not None and self._sub is None:
            self.attach(self._bus)

    def detach(self) -> None:
        if self._sub is not None:
            self._sub.close()
            self._sub = None
        self._bus = None

    def feed(self, msg: Message) -> None:
        """Update from one perception message."""
        ev = msg.event
        match ev:
            case FaceFound():
                self._set("face_present", True, msg)
            case FaceLost():
                self._set("face_present", False, msg)
            case SpeechStarted():
                self._set("user_speaking", True, msg)
            case SpeechEnded():
                self._set("user_speaking", False, msg)
            case EmotionSample():
                self.last_emotion = ev.emotion
            case GazeSample():
                self.last_gaze = ev.direction

    def _set(self, name: str, value: bool, msg: Message) -> None:
        setattr(self, name, value)
        self.since[name] = msg

    def holding(self, event_name: str) -> Message | None:
        """The message that made the state of DSL event ``event_name`` true, if that state holds
        now (``face_found`` while a face is present, ...); None for events that are not states or
        whose state does not hold."""
        state = STATE_EVENTS.get(event_name)
        if state is None or getattr(self, state[0]) != state[1]:
            return None
        return self.since.get(state[0])

    def as_variables(self) -> dict[str, object]:
        """The live part of the script's ``perception`` variable."""
        return {
            "face_present": self.face_present,
            "user_speaking": self.user_speaking,
            "last_emotion": self.last_emotion,
            "last_gaze": self.last_gaze,
        }

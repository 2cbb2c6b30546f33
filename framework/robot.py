"""The robot backend interface and the robot's expressive state.

:class:`ExpressiveState` is the part of the robot the 14 adaptive actions change (SPEC section
3): volume, speech rate and pitch (each a level: low / normal / high), gesture style (calm /
normal / vivid), body movements on/off, robot gaze on/off, and the gaze strategy (human,
stare, random). :meth:`ExpressiveState.apply` is the one place that defines what an adaptive
action does, within bounds; the simulated Pepper, the simulator's batch path and the decision
module all use it.

:class:`RobotBackend` is what actions drive. A backend is constructed without touching any
hardware; :meth:`RobotBackend.setup` connects it (py_trees' construction / setup split), so a
script can be loaded, validated and planned without a robot.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from framework.events import GAZE_STRATEGIES

if TYPE_CHECKING:
    from framework.bus import EventBus
    from framework.clock import Clock
    from framework.features import RoundObservation

#: The 14 adaptive actions, in the canonical order used for the ``action`` feature column.
ADAPTIVE_ACTIONS: tuple[str, ...] = (
    "nothing",
    "louder",
    "quieter",
    "gesture_normal",
    "gesture_calm",
    "gesture_vivid",
    "faster",
    "slower",
    "pitch_higher",
    "pitch_lower",
    "movements_on",
    "movements_off",
    "gaze_on",
    "gaze_off",
)

LEVELS: tuple[str, ...] = ("low", "normal", "high")
GESTURE_STYLES: tuple[str, ...] = ("calm", "normal", "vivid")

Level = Literal["low", "normal", "high"]

#: Physical values behind each level (used by backends to render the state).
VOLUME_PERCENT = {"low": 50, "normal": 70, "high": 90}
SPEECH_RATE_WPM = {"low": 110, "normal": 140, "high": 170}
PITCH_FACTOR = {"low": 0.9, "normal": 1.0, "high": 1.1}


def _step(level: str, delta: int) -> str:
    i = LEVELS.index(level) + delta
    return LEVELS[max(0, min(len(LEVELS) - 1, i))]


@dataclass(frozen=True)
class ExpressiveState:
    """The robot's expressive state; immutable, so every change is a new value."""

    volume: str = "normal"
    speech_rate: str = "normal"
    pitch: str = "normal"
    gesture_style: str = "normal"
    movements: bool = True
    gaze: bool = True
    gaze_strategy: str = "human"

    def __post_init__(self) -> None:
        for name in ("volume", "speech_rate", "pitch"):
            if getattr(self, name) not in LEVELS:
                raise ValueError(f"{name} must be one of {LEVELS}")
        if self.gesture_style not in GESTURE_STYLES:
            raise ValueError(f"gesture_style must be one of {GESTURE_STYLES}")
        if self.gaze_strategy not in GAZE_STRATEGIES:
            raise ValueError(f"gaze_strategy must be one of {GAZE_STRATEGIES}")

    def apply(self, action: str) -> ExpressiveState:
        """The state after adaptive ``action`` (bounded: louder at 'high' stays 'high')."""
        r = dataclasses.replace
        match action:
            case "nothing":
                return self
            case "louder":
                return r(self, volume=_step(self.volume, +1))
            case "quieter":
                return r(self, volume=_step(self.volume, -1))
            case "gesture_normal":
                return r(self, gesture_style="normal")
            case "gesture_calm":
                return r(self, gesture_style="calm")
            case "gesture_vivid":
                return r(self, gesture_style="vivid")
            case "faster":
                return r(self, speech_rate=_step(self.speech_rate, +1))
            case "slower":
                return r(self, speech_rate=_step(self.speech_rate, -1))
            case "pitch_higher":
                return r(self, pitch=_step(self.pitch, +1))
            case "pitch_lower":
                return r(self, pitch=_step(self.pitch, -1))
            case "movements_on":
                return r(self, movements=True)
            case "movements_off":
                return r(self, movements=False)
            case "gaze_on":
                return r(self, gaze=True)
            case "gaze_off":
                return r(self, gaze=False)
        raise ValueError(f"unknown adaptive action {action!r}")

    def with_gaze_strategy(self, strategy: str) -> ExpressiveState:
        return dataclasses.replace(self, gaze_strategy=strategy)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ExpressiveState:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


class RobotBackend(ABC):
    """What actions drive: a simulated Pepper, a real robot, or a test double.

    Implementations publish the robot's own events (speech started/finished, actions, state
    changes) on the bus, and a simulated backend also publishes the simulated user's
    perception events. All waiting goes through ``self.clock``.
    """

    name: str = "robot"

    def __init__(self) -> None:
        self.state = ExpressiveState()
        self.bus: EventBus | None = None
        self.clock: Clock | None = None

    async def setup(self, bus: EventBus, clock: Clock) -> None:
        """Connect to the robot (or start the simulation); called once before a run."""
        self.bus = bus
        self.clock = clock

    async def shutdown(self) -> None:  # noqa: B027 - optional hook
        """Release the robot; called once after a run, also after errors."""

    @abstractmethod
    async def say(self, text: str, *, question: bool = False) -> float:
        """Speak ``text`` and return when done; returns the speech duration in seconds.

        ``question=True`` marks a question to the user: a simulated backend then starts the
        simulated user's answer once the robot has finished speaking.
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

    def judge(self, before: RoundObservation, robot_before: ExpressiveState, action: str,
              after: RoundObservation) -> str | None:
        """The ground-truth label of an action, where the backend knows it.

        A simulated backend answers with its simulated user's expert-system label (``good``,
        ``bad`` or ``neutral``); a real robot returns None.
        """
        return None

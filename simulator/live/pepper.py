"""The simulated Pepper: a :class:`~framework.interaction.robot.RobotBackend` in clock time.

It holds the robot's expressive state, "speaks" for a duration that depends on the text's word
count and the speech-rate level
(:data:`~framework.interaction.expressive_state.SPEECH_RATE_WPM`), and publishes what a real
Pepper publishes: ``RobotSpeechStarted`` / ``RobotSpeechFinished`` around every utterance,
``ActionExecuted`` for gestures and adaptive actions, ``RobotStateChanged`` whenever the
expressive state changes, ``HeadMoved`` for ``look_at``.

It knows nothing of the person in front of it: the simulated user
(:class:`~simulator.live.participant.SimulatedParticipant`) perceives the robot on the bus, as
a person perceives a real robot, and answers with perception events.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from framework.core.events import (
    ActionExecuted,
    HeadMoved,
    RobotSpeechFinished,
    RobotSpeechStarted,
    RobotStateChanged,
)
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.robot import MIN_SPEECH_S, SENTENCE_PAUSE_S, RobotBackend, speech_duration

if TYPE_CHECKING:
    from framework.core.bus import EventBus
    from framework.core.clock import Clock

log = logging.getLogger("adaptive_hri.pepper")

__all__ = ["GESTURE_DURATION_S", "MIN_SPEECH_S", "SENTENCE_PAUSE_S", "SimulatedPepper", "speech_duration"]

#: How long a gesture takes in each gesture style, seconds.
GESTURE_DURATION_S = {"calm": 2.5, "normal": 2.0, "vivid": 1.6}


class SimulatedPepper(RobotBackend):
    """A Pepper robot simulated in clock time."""

    name = "simulated-pepper"

    def __init__(self, robot_id: str = "pepper") -> None:
        super().__init__()
        self.robot_id = robot_id

    async def setup(self, bus: EventBus, clock: Clock) -> None:
        """Start the simulation: announce the initial expressive state."""
        await super().setup(bus, clock)
        await bus.publish(RobotStateChanged(robot=self.robot_id, state=self.state.to_dict(), cause="setup"))

    def _require(self) -> tuple[EventBus, Clock]:
        if self.bus is None or self.clock is None:
            raise RuntimeError("SimulatedPepper.setup(bus, clock) must be called first")
        return self.bus, self.clock

    async def say(self, text: str, *, question: bool = False) -> float:
        bus, clock = self._require()
        duration = speech_duration(text, self.state.speech_rate)
        await bus.publish(
            RobotSpeechStarted(robot=self.robot_id, text=text, duration=round(duration, 6), question=question)
        )
        await clock.sleep(duration)
        await bus.publish(RobotSpeechFinished(robot=self.robot_id, text=text))
        return duration

    async def gesture(self, name: str) -> None:
        bus, clock = self._require()
        style = self.state.gesture_style
        await bus.publish(
            ActionExecuted(robot=self.robot_id, name="gesture", params={"name": name, "style": style})
        )
        await clock.sleep(GESTURE_DURATION_S[style])

    async def set_state(self, state: ExpressiveState, *, cause: str = "") -> None:
        bus, _ = self._require()
        self.state = state
        await bus.publish(RobotStateChanged(robot=self.robot_id, state=state.to_dict(), cause=cause))

    async def apply_adaptive(self, action: str) -> ExpressiveState:
        bus, _ = self._require()
        new = self.state.apply(action)  # raises ValueError for an unknown action, before publishing
        await bus.publish(ActionExecuted(robot=self.robot_id, name=action, adaptive=True))
        await self.set_state(new, cause=action)
        return new

    async def look_at(self, yaw: float, pitch: float) -> None:
        bus, _ = self._require()
        await bus.publish(HeadMoved(robot=self.robot_id, yaw=yaw, pitch=pitch))

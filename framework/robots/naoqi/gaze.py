"""The robot's gaze behaviour on Pepper: gaze on/off and the three gaze strategies.

* **gaze on**: ``ALBasicAwareness.setEnabled(True)`` with tracking mode ``Head`` (the robot finds
  and follows the person's face) and the strategy's engagement mode;
* **gaze off**: ``ALBasicAwareness.setEnabled(False)`` and ``ALTracker.stopTracker()`` (nothing
  moves the head to follow the person);
* **stare** (constant contact): engagement ``FullyEngaged`` - "as soon as the robot is engaged
  with a person, it stops listening to stimuli and stays engaged with the same person";
* **human** (human-like contact and aversion): engagement ``SemiEngaged``, and a timed loop:
  contact for ``human_contact_s`` seconds, then ``pauseAwareness()``, an aversion of the head
  diagonally down-left or down-right (``ALMotion.setAngles(["HeadYaw", "HeadPitch"], ...)``) for
  ``human_aversion_s`` seconds, then ``resumeAwareness()``;
* **random**: engagement ``Unengaged``, awareness paused, and a new random head direction every
  ``random_interval_s`` seconds (one in three of them: contact, i.e. awareness resumed).

Timing goes through the run's clock; the random draws come from a seeded RNG (``gaze_seed``), so
two runs with the same seed move the head the same way.
"""

from __future__ import annotations

import asyncio
import logging
import random

from framework.core.clock import Clock
from framework.robots.naoqi.bridge import QiBridge
from framework.robots.naoqi.config import NaoqiConfig
from framework.robots.naoqi.errors import NaoqiError
from framework.robots.naoqi.mapping import ENGAGEMENT_MODE, TRACKING_MODE

log = logging.getLogger("adaptive_hri.naoqi")

#: Pepper head joint limits, radians (the look_at action's bounds).
HEAD_YAW_LIMIT = 2.0857
HEAD_PITCH_MIN, HEAD_PITCH_MAX = -0.7068, 0.6371
#: Aversion head offset (yaw, pitch) in radians: diagonal, slightly down.
AVERSION_YAW, AVERSION_PITCH = 0.35, 0.2
RANDOM_YAW, RANDOM_PITCH = 0.6, 0.3


def clamp_head(yaw: float, pitch: float) -> tuple[float, float]:
    """``(yaw, pitch)`` within Pepper's head joint limits."""
    return (max(-HEAD_YAW_LIMIT, min(HEAD_YAW_LIMIT, yaw)), max(HEAD_PITCH_MIN, min(HEAD_PITCH_MAX, pitch)))


class GazeController:
    """Renders gaze on/off and the gaze strategy with ALBasicAwareness, ALTracker and ALMotion."""

    def __init__(self, bridge: QiBridge, clock: Clock, config: NaoqiConfig) -> None:
        self.bridge = bridge
        self.clock = clock
        self.config = config
        self.rng = random.Random(f"naoqi-gaze|{config.gaze_seed}")
        self.enabled: bool | None = None
        self.strategy: str | None = None
        self._task: asyncio.Task[None] | None = None

    async def apply(self, enabled: bool, strategy: str) -> None:
        """Make the robot's gaze ``enabled`` with ``strategy`` (only changed parts are sent)."""
        if enabled == self.enabled and strategy == self.strategy:
            return
        await self._stop_loop()
        ba = "ALBasicAwareness"
        if not enabled:
            await self.bridge.call(ba, "setEnabled", False)
            await self.bridge.call("ALTracker", "stopTracker")
        else:
            if strategy != self.strategy or self.enabled is not True:
                await self.bridge.call(ba, "setEngagementMode", ENGAGEMENT_MODE[strategy])
                await self.bridge.call(ba, "setTrackingMode", TRACKING_MODE)
            await self.bridge.call(ba, "setEnabled", True)
            await self.bridge.call(ba, "resumeAwareness")
            if strategy in ("human", "random"):
                self._task = asyncio.ensure_future(self._human() if strategy == "human" else self._random())
                self._task.set_name(f"naoqi-gaze-{strategy}")
        self.enabled, self.strategy = enabled, strategy

    async def stop(self) -> None:
        """End the strategy's timed movements; the next :meth:`apply` renders everything again."""
        await self._stop_loop()
        self.enabled = self.strategy = None

    async def _stop_loop(self) -> None:
        task, self._task = self._task, None
        if task is not None and not task.done():
            task.cancel()
            await asyncio.wait([task], timeout=2.0)
            if not task.done():
                log.warning("naoqi gaze: the %s loop did not stop", self.strategy)

    async def _head(self, yaw: float, pitch: float) -> None:
        y, p = clamp_head(yaw, pitch)
        await self.bridge.call(
            "ALMotion", "setAngles", ["HeadYaw", "HeadPitch"], [y, p], float(self.config.head_speed)
        )

    async def _human(self) -> None:
        c = self.config
        try:
            task = asyncio.current_task()
            while task is self._task:
                await self.clock.sleep(self.rng.uniform(*c.human_contact_s))
                side = self.rng.choice((-1.0, 1.0))
                await self.bridge.call("ALBasicAwareness", "pauseAwareness")
                await self._head(side * AVERSION_YAW, AVERSION_PITCH)
                await self.clock.sleep(self.rng.uniform(*c.human_aversion_s))
                await self.bridge.call("ALBasicAwareness", "resumeAwareness")
        except NaoqiError as exc:
            if not self.bridge.disconnected.is_set():  # a lost robot is reported by the run, once
                log.warning("naoqi gaze (human): %s", exc)

    async def _random(self) -> None:
        c = self.config
        try:
            task = asyncio.current_task()
            while task is self._task:
                if self.rng.random() < 1 / 3:
                    await self.bridge.call("ALBasicAwareness", "resumeAwareness")
                else:
                    await self.bridge.call("ALBasicAwareness", "pauseAwareness")
                    await self._head(
                        self.rng.uniform(-RANDOM_YAW, RANDOM_YAW),
                        self.rng.uniform(-RANDOM_PITCH, RANDOM_PITCH),
                    )
                await self.clock.sleep(self.rng.uniform(*c.random_interval_s))
        except NaoqiError as exc:
            if not self.bridge.disconnected.is_set():  # a lost robot is reported by the run, once
                log.warning("naoqi gaze (random): %s", exc)

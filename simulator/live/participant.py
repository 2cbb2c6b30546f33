"""The simulated participant: a simulated user sitting in front of the robot, on the bus.

It perceives the robot as a person perceives a real one, through what the robot does on the bus
(:mod:`framework.core.events`):

* ``RobotStateChanged`` - how the robot speaks and moves now (its expressive state);
* ``ActionExecuted`` with ``adaptive=True`` - the adaptive action the robot took: the user's
  reaction to it shows in the next answer;
* ``RobotSpeechStarted`` with ``question=True``, then ``RobotSpeechFinished`` - the robot asked
  something and has finished asking: the user answers.

and it answers as a perception source would, by publishing timed perception events: ``FaceFound``
when it sits down (:meth:`SimulatedParticipant.setup`), and for each question the events of
:meth:`simulator.user.simulated_user.SimulatedUser.answer` (speech, gaze and emotion samples,
the user's questions, ending with ``SilenceDetected``), each at its time through the clock, by a
background task. ``FaceLost`` when it leaves (:meth:`SimulatedParticipant.shutdown`).

The robot backend knows nothing of it; the session (the composition root) starts both.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
from collections.abc import Coroutine
from typing import Any

from framework.core.bus import EventBus, Subscription
from framework.core.clock import Clock
from framework.core.events import (
    ActionExecuted,
    ErrorEvent,
    Event,
    FaceFound,
    FaceLost,
    Message,
    RobotSpeechFinished,
    RobotSpeechStarted,
    RobotStateChanged,
)
from framework.interaction.expressive_state import ExpressiveState
from simulator.user.simulated_user import SimulatedUser, TimedEvent

log = logging.getLogger("adaptive_hri.participant")


class SimulatedParticipant:
    """A :class:`SimulatedUser` in front of the robot, perceiving it and answering on the bus."""

    def __init__(self, user: SimulatedUser, *, source: str = "sim", robot: str = "pepper") -> None:
        self.user = user
        self.source = source
        self.robot = robot
        self.robot_state = ExpressiveState()
        self.questions_answered = 0
        self._pending_action: str | None = None
        self._question: str | None = None
        self._bus: EventBus | None = None
        self._clock: Clock | None = None
        self._sub: Subscription | None = None
        self._answer_task: asyncio.Task[None] | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    async def setup(self, bus: EventBus, clock: Clock) -> None:
        """Sit down in front of the robot: watch it on the bus; the face is found at once."""
        self._bus, self._clock = bus, clock
        self._sub = bus.on(f"robot/{self.robot}/#", self._perceive, name=f"participant:{self.source}")
        await bus.publish(FaceFound(source=self.source))

    async def start_talk(self, talk: int, gaze_strategy: str) -> None:
        """A new talk with the same person begins (the robot uses ``gaze_strategy``)."""
        await self._stop_answer()
        self._pending_action = None
        self._question = None
        self.user.start_talk(talk, gaze_strategy)

    async def shutdown(self) -> None:
        """Leave: stop answering, stop watching; the face is lost."""
        if self._sub is not None:
            self._sub.close()
            self._sub = None
        await self._stop_answer()
        tasks = list(self._tasks)
        for t in tasks:
            t.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
        self._tasks.clear()
        if self._bus is not None:
            with contextlib.suppress(Exception):
                self._bus.publish_nowait(FaceLost(source=self.source))

    # ------------------------------------------------------------------ perceiving the robot
    async def _perceive(self, msg: Message) -> None:
        ev = msg.event
        if isinstance(ev, RobotStateChanged):
            self.robot_state = ExpressiveState.from_dict(ev.state)
        elif isinstance(ev, ActionExecuted):
            if ev.adaptive:
                self._pending_action = ev.name
        elif isinstance(ev, RobotSpeechStarted):
            self._question = ev.text if ev.question else None
        elif isinstance(ev, RobotSpeechFinished) and self._question is not None:
            prompt, self._question = self._question, None
            await self._answer(prompt)

    async def _answer(self, prompt: str) -> None:
        self.questions_answered += 1
        await self._stop_answer()
        events = self.user.answer(prompt, self.robot_state, self._pending_action)
        self._pending_action = None
        self._answer_task = self._spawn(self._play(events), "simulated-user-answer")

    async def _play(self, events: list[TimedEvent]) -> None:
        """Publish each timed event at its time (relative to the end of the question)."""
        assert self._bus is not None and self._clock is not None
        bus, clock = self._bus, self._clock
        start = clock.now()
        for t, ev in sorted(events, key=lambda te: te[0]):
            delay = start + t - clock.now()
            if delay > 0:
                await clock.sleep(delay)
            await bus.publish(_with_source(ev, self.source))

    async def _stop_answer(self) -> None:
        task, self._answer_task = self._answer_task, None
        if task is not None and not task.done():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    def _spawn(self, coro: Coroutine[Any, Any, None], name: str) -> asyncio.Task[None]:
        task: asyncio.Task[None] = asyncio.get_running_loop().create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task[None]) -> None:
        """Forget a finished background task; report its failure on the bus, never silently."""
        self._tasks.discard(task)
        if task.cancelled() or task.exception() is None:
            return
        exc = task.exception()
        log.error("simulated participant: %s failed: %r", task.get_name(), exc)
        if self._bus is not None:
            self._bus.publish_nowait(
                ErrorEvent(source=f"participant:{task.get_name()}", message=f"{type(exc).__name__}: {exc}")
            )


def _with_source(ev: Event, source: str) -> Event:
    """The event as published by this participant's perception source (``sim`` by default)."""
    if getattr(ev, "source", source) == source:
        return ev
    return dataclasses.replace(ev, source=source)  # type: ignore[call-arg]

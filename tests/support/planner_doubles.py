"""Test doubles for planner tests: a scripted robot, a recording decision module, and a script run
on them in virtual time (:func:`run`).

:class:`ScriptedRobot` is a :class:`~framework.interaction.robot.RobotBackend` that "speaks" for a fixed
time per word (through the clock) and, after every question, publishes the next scripted
answer's perception events on the bus at their scripted times (through the clock), like a
(very simple) simulated Pepper. Tests script exactly what the user does, so the planner's
timeouts, interrupts and round recording can be checked precisely.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from framework.core.bus import EventBus
from framework.core.clock import VirtualClock
from framework.core.events import (
    EmotionSample,
    Event,
    GazeSample,
    Message,
    QuestionDetected,
    RobotSpeechFinished,
    RobotSpeechStarted,
    SilenceDetected,
    SpeechEnded,
    SpeechStarted,
)
from framework.decision.module import Decision, DecisionContext, DecisionModule, Feedback
from framework.dsl.loader import load_script
from framework.interaction.action import ACTIONS, Action, ActionContext, register_action
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState
from framework.interaction.robot import RobotBackend
from framework.runtime.operator import OperatorHooks
from framework.runtime.planner import Planner, TalkResult

TimedEvents = list[tuple[float, Event]]
SECONDS_PER_WORD = 0.25


def ensure_builtin_actions() -> None:
    """Import the built-in actions; register minimal stand-ins for any that are missing."""
    try:
        import actions  # noqa: F401 - registers the built-ins once they exist
    except ImportError:  # pragma: no cover
        pass

    def make(
        name: str,
        params: dict[str, Any],
        body: Callable[[ActionContext, dict[str, Any]], Any],
        adaptive: bool = False,
    ) -> None:
        if name in ACTIONS:
            return

        async def execute(self: Action, ctx: ActionContext, p: dict[str, Any]) -> Any:
            return await body(ctx, p)

        cls = type(
            f"Stub_{name}",
            (Action,),
            {"name": name, "parameters": params, "adaptive": adaptive, "execute": execute},
        )
        register_action(cls)

    text = {
        "type": "object",
        "properties": {"text": {"type": "string"}},
        "required": ["text"],
        "additionalProperties": False,
    }
    make("say", text, lambda c, p: c.robot.say(p["text"]))
    make("ask", text, lambda c, p: c.robot.say(p["text"], question=True))
    make(
        "wait",
        {
            "type": "object",
            "properties": {"seconds": {"type": "number", "minimum": 0}},
            "required": ["seconds"],
            "additionalProperties": False,
        },
        lambda c, p: c.clock.sleep(float(p["seconds"])),
    )
    make(
        "gesture",
        {
            "type": "object",
            "properties": {"name": {"type": "string"}},
            "required": ["name"],
            "additionalProperties": False,
        },
        lambda c, p: c.robot.gesture(p["name"]),
    )
    for a in ADAPTIVE_ACTIONS:
        make(
            a,
            {"type": "object", "properties": {}, "additionalProperties": False},
            lambda c, p, a=a: c.robot.apply_adaptive(a),
            adaptive=True,
        )  # type: ignore[misc]


def answer(
    duration: float = 5.0,
    *,
    emotion: str = "neutral",
    gaze: str = "contact",
    question: str | None = None,
    silence: bool = True,
    samples: int = 4,
) -> TimedEvents:
    """A scripted answer: speech, ``samples`` emotion+gaze samples, optional question, silence."""
    ev: TimedEvents = [(0.2, SpeechStarted())]
    for i in range(samples):
        t = 0.3 + i * (duration - 0.6) / max(1, samples)
        ev += [(t, EmotionSample(emotion=emotion)), (t, GazeSample(direction=gaze))]
    if question is not None:
        ev.append((duration * 0.6, QuestionDetected(text=question)))
    ev.append((duration - 0.3, SpeechEnded(duration=duration - 0.5)))
    if silence:
        ev.append((duration, SilenceDetected(duration=1.0)))
    return ev


class ScriptedRobot(RobotBackend):
    """A robot double that plays scripted user answers after each question."""

    name = "scripted"

    def __init__(self, answers: Sequence[TimedEvents] | Callable[[int, str], TimedEvents] = ()) -> None:
        super().__init__()
        self._answers = answers
        self.said: list[tuple[float, str, bool]] = []
        self.gestures: list[str] = []
        self.adaptive: list[str] = []
        self.questions = 0
        self._tasks: list[asyncio.Task[None]] = []

    def _next_answer(self, text: str) -> TimedEvents:
        i = self.questions
        if callable(self._answers):
            return self._answers(i, text)
        if i < len(self._answers):
            return list(self._answers[i])
        return answer()

    async def say(self, text: str, *, question: bool = False) -> float:
        assert self.bus is not None and self.clock is not None
        duration = SECONDS_PER_WORD * max(1, len(text.split()))
        self.said.append((self.clock.now(), text, question))
        await self.bus.publish(RobotSpeechStarted(text=text, duration=duration, question=question))
        await self.clock.sleep(duration)
        await self.bus.publish(RobotSpeechFinished(text=text))
        if question:
            events = self._next_answer(text)
            self.questions += 1
            self._tasks.append(asyncio.get_running_loop().create_task(self._play(events)))
        return duration

    async def _play(self, events: TimedEvents) -> None:
        assert self.bus is not None and self.clock is not None
        t0 = self.clock.now()
        for t, ev in sorted(events, key=lambda x: x[0]):
            await self.clock.sleep(t0 + t - self.clock.now())
            await self.bus.publish(ev)

    async def gesture(self, name: str) -> None:
        self.gestures.append(name)

    async def apply_adaptive(self, action: str) -> ExpressiveState:
        self.adaptive.append(action)
        return await super().apply_adaptive(action)

    async def shutdown(self) -> None:
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)


def happier_is_good(feedback: Feedback) -> str:
    """A test judge: ``good`` when the user got happier after the action, else ``neutral``."""
    before, after = feedback.context.observation, feedback.after
    return "good" if after.emotions.get("happy", 0) > before.emotions.get("happy", 0) else "neutral"


class RecordingDecision(DecisionModule):
    """Cycles through ``actions`` and records every context and feedback it gets."""

    name = "recording"

    def __init__(self, actions: Sequence[str] = ("louder",), fail: bool = False) -> None:
        self.actions = tuple(actions)
        self.fail = fail
        self.contexts: list[DecisionContext] = []
        self.feedbacks: list[Feedback] = []

    async def decide(self, context: DecisionContext) -> Decision:
        self.contexts.append(context)
        if self.fail:
            raise RuntimeError("model exploded")
        return Decision(action=self.actions[(len(self.contexts) - 1) % len(self.actions)], reason="test")

    async def feedback(self, feedback: Feedback) -> None:
        self.feedbacks.append(feedback)


# --------------------------------------------------------------------------- running a script
def run(
    script_path: Path | str,
    robot: ScriptedRobot | None = None,
    *,
    decision: DecisionModule | None = None,
    events: Sequence[tuple[float, Event]] = (),
    variables: dict[str, Any] | None = None,
    stop_at: float | None = None,
    operator: OperatorHooks | None = None,
) -> tuple[TalkResult, ScriptedRobot, list[Message]]:
    """Run a script on the scripted robot in virtual time; ``events`` are published at their times."""
    ensure_builtin_actions()
    script = load_script(script_path)
    robot = robot or ScriptedRobot()
    clock = VirtualClock()

    async def main() -> tuple[TalkResult, list[Message]]:
        bus = EventBus(clock)
        await bus.start()
        await robot.setup(bus, clock)
        log = bus.subscribe("#", maxsize=100_000)
        planner = Planner(
            script,
            bus=bus,
            clock=clock,
            robot=robot,
            decision=decision,
            variables=variables,
            judge=happier_is_good,
            operator=operator,
        )

        async def extra() -> None:
            for t, ev in sorted(events, key=lambda x: x[0]):
                await clock.sleep(t - clock.now())
                await bus.publish(ev)

        async def stopper() -> None:
            assert stop_at is not None
            await clock.sleep(stop_at)
            planner.stop()

        side = [asyncio.get_running_loop().create_task(extra())]
        if stop_at is not None:
            side.append(asyncio.get_running_loop().create_task(stopper()))
        result = await planner.run()
        for t in side:
            t.cancel()
        await robot.shutdown()
        await bus.stop()
        msgs = []
        while (m := log.get_nowait()) is not None:
            msgs.append(m)
        return result, msgs

    result, msgs = clock.run(main())
    return result, robot, msgs


def write(tmp_path: Path, body: str, name: str = "s.yaml") -> Path:
    """A script file of ``body`` (its steps and the rest) in ``tmp_path``."""
    f = tmp_path / name
    f.write_text('version: "1"\nname: test\n' + body)
    return f


def said(robot: ScriptedRobot) -> list[str]:
    """What the robot said, in order."""
    return [text for _, text, _ in robot.said]

"""Speech actions: ``say`` (a statement) and ``ask`` (a question the user answers).

Both speak through :meth:`framework.interaction.robot.RobotBackend.say` with the robot's current
expressive state (volume, rate, pitch). ``ask`` marks the utterance as a question, so a
simulated backend starts the simulated user's answer when the robot has finished speaking;
the planner then waits for the user's ``SilenceDetected``. Template variables in ``text`` are
expanded by the planner before the action runs.
"""

from __future__ import annotations

from typing import Any, ClassVar

from framework.interaction.action import Action, ActionContext, register_action

_TEXT_PARAMS: dict[str, Any] = {
    "type": "object",
    "properties": {
        "text": {"type": "string", "minLength": 1, "description": "what the robot says (may use {variables})"}
    },
    "required": ["text"],
    "additionalProperties": False,
}


class _Speech(Action):
    """Speaking takes longer for longer texts: the timeout grows by 1 s per 5 characters."""

    def timeout_for(self, params: dict[str, Any]) -> float | None:
        base = self.timeout
        return None if base is None else base + len(str(params.get("text", ""))) / 5.0


@register_action
class Say(_Speech):
    """Speak a sentence; returns when the robot has finished (the duration in seconds)."""

    name: ClassVar[str] = "say"
    description: ClassVar[str] = "Speak a sentence with the current voice settings."
    parameters: ClassVar[dict[str, Any]] = _TEXT_PARAMS

    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> float:
        return await ctx.robot.say(str(params["text"]))


@register_action
class Ask(_Speech):
    """Ask the user a question; the user's answer follows (ends with silence_detected)."""

    name: ClassVar[str] = "ask"
    description: ClassVar[str] = "Ask the user a question; the user's answer starts when the robot stops."
    parameters: ClassVar[dict[str, Any]] = _TEXT_PARAMS

    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> float:
        return await ctx.robot.say(str(params["text"]), question=True)

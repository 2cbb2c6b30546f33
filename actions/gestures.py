"""Gesture actions: ``gesture`` plays a named gesture/animation; ``animation`` is an alias.

The robot backend styles the gesture with its current ``gesture_style`` (calm / normal /
vivid), which the adaptive actions ``gesture_calm`` etc. change.
"""

from __future__ import annotations

from typing import Any, ClassVar

from framework.interaction.action import Action, ActionContext, register_action

_GESTURE_PARAMS: dict[str, Any] = {
    "type": "object",
    "properties": {
        "name": {
            "type": "string",
            "minLength": 1,
            "description": "gesture / animation name, e.g. wave, nod, explain",
        }
    },
    "required": ["name"],
    "additionalProperties": False,
}


@register_action
class Gesture(Action):
    """Play a gesture by name in the robot's current gesture style."""

    name: ClassVar[str] = "gesture"
    description: ClassVar[str] = "Play a gesture (e.g. wave, nod) in the current gesture style."
    parameters: ClassVar[dict[str, Any]] = _GESTURE_PARAMS

    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> None:
        await ctx.robot.gesture(str(params["name"]))


@register_action
class Animation(Gesture):
    """Alias of :class:`Gesture` (Pepper calls its gestures animations)."""

    name: ClassVar[str] = "animation"
    description: ClassVar[str] = "Alias of 'gesture': play an animation by name."

"""Gaze actions: ``gaze_strategy`` (how the robot looks at the user) and ``look_at``.

The strategies are the paper's (from the authors' earlier work): ``human`` - human-like eye
contact and aversion, ``stare`` - constant contact, ``random``. The strategy is part of the
robot's expressive state, so the simulated user (and the feature vector) see it.
"""

from __future__ import annotations

from typing import Any, ClassVar

from framework.core.events import GAZE_STRATEGIES
from framework.interaction.action import Action, ActionContext, register_action


@register_action
class GazeStrategy(Action):
    """Switch the robot's gaze strategy (human, stare or random)."""

    name: ClassVar[str] = "gaze_strategy"
    description: ClassVar[str] = "Set the robot's gaze strategy: human, stare or random."
    parameters: ClassVar[dict[str, Any]] = {
        "type": "object",
        "properties": {
            "strategy": {
                "enum": list(GAZE_STRATEGIES),
                "description": "human-like contact and aversion, constant stare, or random",
            }
        },
        "required": ["strategy"],
        "additionalProperties": False,
    }

    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> None:
        robot = ctx.robot
        strategy = str(params["strategy"])
        await robot.set_state(robot.state.with_gaze_strategy(strategy), cause=f"gaze_strategy:{strategy}")


@register_action
class LookAt(Action):
    """Turn the head to (yaw, pitch) radians; both default to 0 (straight ahead)."""

    name: ClassVar[str] = "look_at"
    description: ClassVar[str] = "Turn the robot's head to yaw/pitch (radians; 0, 0 is straight ahead)."
    parameters: ClassVar[dict[str, Any]] = {
        "type": "object",
        "properties": {
            "yaw": {
                "type": "number",
                "minimum": -2.1,
                "maximum": 2.1,
                "description": "left(+)/right(-) in radians",
            },
            "pitch": {
                "type": "number",
                "minimum": -0.71,
                "maximum": 0.64,
                "description": "down(+)/up(-) in radians",
            },
        },
        "additionalProperties": False,
    }

    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> None:
        await ctx.robot.look_at(float(params.get("yaw", 0.0)), float(params.get("pitch", 0.0)))

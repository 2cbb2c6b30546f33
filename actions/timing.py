"""The ``wait`` action: pause the script for some seconds of clock time.

Under the virtual clock a wait costs no wall time; under ``--realtime`` it is a real pause.
"""

from __future__ import annotations

from typing import Any, ClassVar

from framework.interaction.action import Action, ActionContext, register_action


@register_action
class Wait(Action):
    """Pause for ``seconds`` (through the run's clock, never a bare sleep)."""

    name: ClassVar[str] = "wait"
    description: ClassVar[str] = "Pause for a number of seconds."
    parameters: ClassVar[dict[str, Any]] = {
        "type": "object",
        "properties": {
            "seconds": {"type": "number", "minimum": 0, "description": "how long to wait, in seconds"}
        },
        "required": ["seconds"],
        "additionalProperties": False,
    }

    def timeout_for(self, params: dict[str, Any]) -> float | None:
        base = self.timeout
        return None if base is None else base + float(params.get("seconds", 0.0))

    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> None:
        await ctx.clock.sleep(float(params["seconds"]))

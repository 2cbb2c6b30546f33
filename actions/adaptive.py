"""The 14 adaptive actions (SPEC section 3), one registered action per name in
:data:`framework.interaction.expressive_state.ADAPTIVE_ACTIONS`.

They are generated from that tuple rather than written out, so the set of actions, the
decision module's candidates and the ``action`` feature column can never disagree. What each
one does to the expressive state (within bounds) is defined once, in
:meth:`~framework.interaction.expressive_state.ExpressiveState.apply`; the actions only ask
the backend to apply it.
"""

from __future__ import annotations

from typing import Any, ClassVar

from framework.interaction.action import Action, ActionContext, register_action
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS

#: One line per adaptive action, for ``hri actions`` and the DSL schema.
DESCRIPTIONS: dict[str, str] = {
    "nothing": "Keep the expressive state as it is.",
    "louder": "Speak louder (volume one level up, at most 'high').",
    "quieter": "Speak more quietly (volume one level down, at least 'low').",
    "gesture_normal": "Use normal gestures.",
    "gesture_calm": "Use calm, small gestures.",
    "gesture_vivid": "Use vivid, large gestures.",
    "faster": "Speak faster (speech rate one level up).",
    "slower": "Speak slower (speech rate one level down).",
    "pitch_higher": "Raise the voice pitch one level.",
    "pitch_lower": "Lower the voice pitch one level.",
    "movements_on": "Turn body movements on.",
    "movements_off": "Turn body movements off.",
    "gaze_on": "Turn the robot's gaze behaviour on.",
    "gaze_off": "Turn the robot's gaze behaviour off.",
}
assert set(DESCRIPTIONS) == set(ADAPTIVE_ACTIONS)


class AdaptiveAction(Action):
    """Base of the generated adaptive actions: no parameters, ``adaptive = True``."""

    adaptive: ClassVar[bool] = True
    parameters: ClassVar[dict[str, Any]] = {"type": "object", "properties": {}, "additionalProperties": False}

    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> Any:
        """Apply this action to the robot's expressive state; returns the new state."""
        return await ctx.robot.apply_adaptive(self.name)


def _class_name(action: str) -> str:
    return "".join(part.capitalize() for part in action.split("_")) + "Action"


#: The generated classes by action name (also available as module attributes).
ADAPTIVE_ACTION_CLASSES: dict[str, type[AdaptiveAction]] = {}
for _name in ADAPTIVE_ACTIONS:
    _cls = type(
        _class_name(_name),
        (AdaptiveAction,),
        {
            "name": _name,
            "description": DESCRIPTIONS[_name],
            "__module__": __name__,
            "__doc__": DESCRIPTIONS[_name],
        },
    )
    ADAPTIVE_ACTION_CLASSES[_name] = register_action(_cls)
    globals()[_cls.__name__] = _cls
del _name, _cls

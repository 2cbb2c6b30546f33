"""Robot actions: one small base class, a registry, and the built-ins.

Importing this package registers the built-in actions (say, ask, wait, gesture/animation,
gaze_strategy, look_at and the 14 adaptive actions). External actions register through the
``adaptive_hri.actions`` entry point group or ``hri run --actions MODULE``; see "Writing a
custom action" (docs/custom_actions.md).
"""

from actions import adaptive, gaze, gestures, speech, timing
from actions.adaptive import ADAPTIVE_ACTION_CLASSES, AdaptiveAction
from framework.interaction.action import ACTIONS, Action, ActionContext, get_action, register_action

__all__ = [
    "ACTIONS",
    "ADAPTIVE_ACTION_CLASSES",
    "Action",
    "ActionContext",
    "AdaptiveAction",
    "adaptive",
    "gaze",
    "gestures",
    "get_action",
    "register_action",
    "speech",
    "timing",
]

"""Robot actions: one small base class, a registry, and the built-ins.

Importing this package registers the built-in actions (say, ask, wait, gesture, gaze strategy
and the 14 adaptive actions). External actions register through the ``adaptive_hri.actions``
entry point group or ``hri run --actions MODULE``; see "Writing a custom action" in the README.
"""

from actions.base import ACTIONS, Action, ActionContext, get_action, register_action

__all__ = ["ACTIONS", "Action", "ActionContext", "get_action", "register_action"]

"""The operator console: watch a run live in the browser and take over any decision
(Wizard-of-Oz), or review a recorded run with a time slider (``docs/console.md``).

* :class:`~framework.runtime.console.server.ConsoleServer` - the web server (starlette +
  uvicorn in the run's event loop, a plain HTML/JS page shipped in ``static/``); live it is
  the planner's :class:`~framework.runtime.operator.OperatorHooks`;
* :mod:`~framework.runtime.console.config` - :class:`ConsoleConfig`, ``[HOST:]PORT``, and the
  check that the ``console`` extra is installed (imports no web code);
* :mod:`~framework.runtime.console.state` - the state model the page renders, folded from bus
  messages; :mod:`~framework.runtime.console.script_tree` - the script as a tree;
* :mod:`~framework.runtime.console.commands` - operator commands, validated before anything
  happens; :mod:`~framework.runtime.console.auth` - loopback by default, a token elsewhere;
* :mod:`~framework.runtime.console.channel` - one browser's bounded outgoing queue;
* :mod:`~framework.runtime.console.replay` - a recorded log and a cursor per browser.

The web stack (starlette, uvicorn, websockets: the ``console`` extra) is imported only by
``server``, ``channel`` and ``auth``'s middleware at run time; the names below that need it are
imported on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from framework.runtime.console.config import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    ConsoleConfig,
    ConsoleError,
    parse_bind,
    require_web_stack,
)

if TYPE_CHECKING:
    from framework.runtime.console.commands import ActionSpec, registered_actions
    from framework.runtime.console.replay import ReplayLog
    from framework.runtime.console.script_tree import script_tree
    from framework.runtime.console.server import ConsoleServer, console_banner

_LAZY = {
    "ActionSpec": "commands",
    "registered_actions": "commands",
    "ReplayLog": "replay",
    "script_tree": "script_tree",
    "ConsoleServer": "server",
    "console_banner": "server",
}

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "ActionSpec",
    "ConsoleConfig",
    "ConsoleError",
    "ConsoleServer",
    "ReplayLog",
    "console_banner",
    "parse_bind",
    "registered_actions",
    "require_web_stack",
    "script_tree",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)

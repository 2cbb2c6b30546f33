"""The action base class and registry.

An action has a ``name``, a JSON-Schema ``parameters`` declaration (validated before a script
runs, with errors at ``file:line:col``), and one required method, :meth:`Action.execute`,
which drives the :class:`~framework.interaction.robot.RobotBackend`. Actions are stateless; construction
does no work.

Example (a complete custom action)::

    from actions import Action, ActionContext, register_action

    @register_action
    class Wave(Action):
        name = "wave"
        description = "Wave with one arm."
        parameters = {"type": "object",
                      "properties": {"arm": {"enum": ["left", "right"]}},
                      "required": ["arm"], "additionalProperties": False}

        async def execute(self, ctx: ActionContext, params: dict) -> None:
            await ctx.robot.gesture(f"wave_{params['arm']}")
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from framework.core.errors import ConfigError, HriError
from framework.core.registry import ACTIONS_GROUP, Plugin, Registry

if TYPE_CHECKING:
    from framework.core.bus import EventBus
    from framework.core.clock import Clock
    from framework.interaction.robot import RobotBackend


#: Seconds of clock time an action may take unless it says otherwise (:attr:`Action.timeout`).
DEFAULT_ACTION_TIMEOUT_S = 60.0


class ActionTimeout(HriError):
    """An action that did not finish within its timeout (the step fails with this message)."""


@dataclass
class ActionContext:
    """What an action may use while it runs."""

    robot: RobotBackend
    bus: EventBus
    clock: Clock
    variables: dict[str, Any] = field(default_factory=dict)


class Action(Plugin, ABC):
    """A named robot action with a declared parameter schema."""

    description: ClassVar[str] = ""
    #: JSON Schema (an ``object`` schema) for the action's parameters.
    parameters: ClassVar[dict[str, Any]] = {"type": "object", "properties": {}, "additionalProperties": False}
    #: True for the 14 adaptive actions the decision module chooses from.
    adaptive: ClassVar[bool] = False
    #: Seconds of clock time :meth:`execute` may take before it is cancelled and its step fails
    #: (None: no limit - only for an action that is bounded some other way). A ``do`` step's
    #: ``timeout:`` overrides it; :meth:`timeout_for` may depend on the parameters.
    timeout: ClassVar[float | None] = DEFAULT_ACTION_TIMEOUT_S

    def timeout_for(self, params: dict[str, Any]) -> float | None:
        """The timeout of one call (default :attr:`timeout`; e.g. ``wait`` adds its seconds)."""
        return self.timeout

    @abstractmethod
    async def execute(self, ctx: ActionContext, params: dict[str, Any]) -> Any:
        """Perform the action; ``params`` are already validated against ``parameters``."""


ACTIONS: Registry[type[Action]] = Registry("action", ACTIONS_GROUP)

A = TypeVar("A", bound=type[Action])


def register_action(cls: A) -> A:
    """Class decorator: register an action class under its ``name``."""
    if not cls.name:
        raise ConfigError(f"action class {cls.__qualname__} needs a non-empty 'name'")
    if cls.parameters.get("type") != "object":
        raise ConfigError(f"action {cls.name!r}: 'parameters' must be an object JSON schema")
    ACTIONS.register(cls.name, cls)
    return cls


def get_action(name: str) -> Action:
    """An instance of the registered action ``name`` (raises ConfigError if unknown)."""
    return ACTIONS.get(name)()

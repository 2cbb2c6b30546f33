"""Operator commands from the browser, validated before anything happens.

A browser sends one JSON object per WebSocket message::

    {"id": 7, "cmd": "say", "text": "Let us take a short break."}

``id`` (optional, an int or a short string) comes back in the answer, ``{"type": "ack", "id":
7, ...}`` or ``{"type": "error", "id": 7, "message": "..."}``, which the page shows next to
the control that sent it. :func:`parse_command` turns the text into one of the typed commands
below or raises :class:`CommandError` with a message meant for the operator; nothing reaches
the planner or the robot before a command passed. Actions are checked as script input is
(:func:`framework.dsl.validation.parameter_problems`, the messages of ``hri validate``): an
unknown action gets a "did you mean", parameters are validated against the action's JSON
Schema and the error names the parameter.

Commands (fields besides ``id`` and ``cmd``; unknown fields are an error):

=================  ==============================================  =========================
``take_control``   ``force`` (bool, take it from another browser),  any browser
                   ``name`` (str, shown to the others)
``release_control``                                                the controlling browser
``pause``          (at the next step boundary)                     controlling, live only
``resume``                                                         controlling, live only
``autonomy``       ``level`` (auto | confirm | manual),             controlling, live only
                   ``deadline_s`` (confirm deadline, optional)
``decide``         ``proposal`` (its id), ``action`` (a candidate)  controlling, live only
``say``            ``text`` (1..max_say_chars, no control chars)   controlling, live only
``action``         ``name``, ``params`` (object, schema-checked)   controlling, live only
``stop``           ``confirm`` (must be true)                      controlling, live only
``seek``           ``t`` (seconds) - replay only                   any browser
``ping``                                                           any browser
``ready``          (the page has drawn its first snapshot)         any browser
=================  ==============================================  =========================
"""

from __future__ import annotations

import json
import math
import unicodedata
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from framework.core.finite import has_non_finite
from framework.core.registry import did_you_mean
from framework.dsl.validation import action_validator, parameter_problems, unknown_action
from framework.interaction.action import ACTIONS
from framework.runtime.console.config import MAX_DEADLINE_S, MIN_DEADLINE_S
from framework.runtime.operator import AUTONOMY_LEVELS, AutonomyLevel

_EMPTY_SCHEMA: dict[str, Any] = {"type": "object", "properties": {}, "additionalProperties": False}
#: Registered actions the operator is not offered: an ``ask`` outside an ``ask`` step opens no
#: round, and a ``wait`` would only delay the operator's own commands.
NOT_OFFERED: frozenset[str] = frozenset({"ask", "wait"})


@dataclass(frozen=True)
class ActionSpec:
    """An action the operator may trigger: name, description, JSON Schema of its parameters."""

    name: str
    description: str = ""
    parameters: Mapping[str, Any] = field(default_factory=lambda: dict(_EMPTY_SCHEMA))
    #: One of the adaptive actions the decision module chooses from.
    adaptive: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "parameters": dict(self.parameters),
            "adaptive": self.adaptive,
        }


def registered_actions() -> list[ActionSpec]:
    """The registered actions (built-ins, plug-ins, ``--actions`` modules) the operator is offered."""
    return [
        ActionSpec(name, cls.description, dict(cls.parameters), bool(cls.adaptive))
        for name, cls in sorted(ACTIONS.items())
        if name not in NOT_OFFERED
    ]


class CommandError(ValueError):
    """A command that was refused; ``str()`` is the message shown on the page."""

    def __init__(self, message: str, msg_id: int | str | None = None) -> None:
        super().__init__(message)
        self.msg_id = msg_id


@dataclass(frozen=True)
class CommandLimits:
    """Bounds on operator input."""

    max_message_bytes: int = 16 * 1024
    max_say_chars: int = 500
    max_name_chars: int = 40
    max_params_bytes: int = 8 * 1024
    min_deadline_s: float = MIN_DEADLINE_S
    max_deadline_s: float = MAX_DEADLINE_S


@dataclass(frozen=True)
class TakeControl:
    force: bool = False
    name: str = ""


@dataclass(frozen=True)
class ReleaseControl:
    pass


@dataclass(frozen=True)
class Pause:
    pass


@dataclass(frozen=True)
class Resume:
    pass


@dataclass(frozen=True)
class SetAutonomy:
    level: AutonomyLevel
    deadline_s: float | None = None


@dataclass(frozen=True)
class Decide:
    proposal: str
    action: str


@dataclass(frozen=True)
class Say:
    text: str


@dataclass(frozen=True)
class RunAction:
    name: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Stop:
    pass


@dataclass(frozen=True)
class Seek:
    t: float


@dataclass(frozen=True)
class Ping:
    pass


@dataclass(frozen=True)
class Ready:
    pass


Command = (
    TakeControl
    | ReleaseControl
    | Pause
    | Resume
    | SetAutonomy
    | Decide
    | Say
    | RunAction
    | Stop
    | Seek
    | Ping
    | Ready
)
#: Commands that need control of the run (and are refused in replay).
CONTROL_COMMANDS: tuple[type, ...] = (Pause, Resume, SetAutonomy, Decide, Say, RunAction, Stop)

_FIELDS: dict[str, frozenset[str]] = {
    "take_control": frozenset({"force", "name"}),
    "release_control": frozenset(),
    "pause": frozenset(),
    "resume": frozenset(),
    "autonomy": frozenset({"level", "deadline_s"}),
    "decide": frozenset({"proposal", "action"}),
    "say": frozenset({"text"}),
    "action": frozenset({"name", "params"}),
    "stop": frozenset({"confirm"}),
    "seek": frozenset({"t"}),
    "ping": frozenset(),
    "ready": frozenset(),
}
COMMAND_NAMES: tuple[str, ...] = tuple(_FIELDS)


def clean_text(value: Any, what: str, max_chars: int, *, allow_empty: bool = False) -> str:
    """A single-line, stripped text without control characters, or :class:`CommandError`."""
    if not isinstance(value, str):
        raise CommandError(f"{what} must be a text")
    text = " ".join(value.split())
    if any(unicodedata.category(c) in ("Cc", "Cf", "Co", "Cs") for c in text):
        raise CommandError(f"{what} must not contain control characters")
    if not text and not allow_empty:
        raise CommandError(f"{what} must not be empty")
    if len(text) > max_chars:
        raise CommandError(f"{what} is too long ({len(text)} characters, at most {max_chars})")
    return text


class ActionCatalog:
    """The actions the operator may trigger, with a compiled validator per parameter schema."""

    def __init__(self, actions: Iterable[ActionSpec]) -> None:
        self.specs: dict[str, ActionSpec] = {}
        self._validators: dict[str, Any] = {}
        for spec in actions:
            if spec.name in self.specs:
                raise ValueError(f"action {spec.name!r} listed twice")
            schema = dict(spec.parameters)
            if schema.get("type") != "object":
                raise ValueError(f"action {spec.name!r}: parameters must be an object JSON Schema")
            # a broken schema fails when the console starts, not on the page
            self._validators[spec.name] = action_validator(spec.name, schema)
            self.specs[spec.name] = spec

    def __contains__(self, name: object) -> bool:
        return name in self.specs

    def validate(self, name: str, params: Mapping[str, Any]) -> None:
        """Raise :class:`CommandError` unless ``name`` is known and ``params`` fit its schema
        (one message per problem, as ``hri validate`` words them)."""
        if name not in self.specs:
            raise CommandError(unknown_action(name, sorted(self.specs)))
        problems = parameter_problems(name, self._validators[name], dict(params))
        if problems:
            raise CommandError("; ".join(p.message for p in problems))

    def to_list(self) -> list[dict[str, Any]]:
        return [s.to_dict() for s in sorted(self.specs.values(), key=lambda s: s.name)]


def _bool(value: Any, what: str) -> bool:
    if not isinstance(value, bool):
        raise CommandError(f"{what} must be true or false")
    return value


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CommandError(f"{what} must be a number")
    return float(value)


class _NonFiniteError(ValueError):
    def __init__(self, token: str) -> None:
        super().__init__(token)
        self.token = token


def _refuse_constant(token: str) -> Any:
    """``json.loads`` accepts NaN, Infinity and -Infinity, which are not JSON: refuse them."""
    raise _NonFiniteError(token)


def parse_command(
    raw: str | bytes, catalog: ActionCatalog, limits: CommandLimits | None = None
) -> tuple[int | str | None, Command]:
    """``(id, command)`` from one browser message, or :class:`CommandError` (with the ``id``
    when it could be read)."""
    lim = limits or CommandLimits()
    too_large = len(raw) > lim.max_message_bytes
    if too_large and len(raw) > 4 * lim.max_message_bytes:
        raise CommandError(f"message too large ({len(raw)} bytes, at most {lim.max_message_bytes})")
    try:
        msg = json.loads(raw, parse_constant=_refuse_constant)
    except _NonFiniteError as exc:
        again = json.loads(raw, parse_constant=lambda _: None)  # only for the id
        msg_id = again.get("id") if isinstance(again, dict) else None
        if not isinstance(msg_id, int | str) or isinstance(msg_id, bool):
            msg_id = None
        raise CommandError(f"{exc.token} is not JSON: numbers must be finite", msg_id) from None
    except (ValueError, UnicodeDecodeError):
        raise CommandError("not a JSON message") from None
    if not isinstance(msg, dict):
        raise CommandError("a command must be a JSON object")
    msg_id = msg.get("id")
    if msg_id is not None and not (
        isinstance(msg_id, int)
        and not isinstance(msg_id, bool)
        or isinstance(msg_id, str)
        and len(msg_id) <= 64
    ):
        raise CommandError("'id' must be an integer or a short text")
    if has_non_finite(msg):  # a number too large for a float (1e999) reads as infinity
        raise CommandError("a number is out of range: numbers must be finite", msg_id)
    if too_large:  # read only for its id, so the page can tell which command was refused
        raise CommandError(f"message too large ({len(raw)} bytes, at most {lim.max_message_bytes})", msg_id)
    try:
        return msg_id, _command(msg, catalog, lim)
    except CommandError as exc:
        raise CommandError(str(exc), msg_id) from None


def _command(msg: dict[str, Any], catalog: ActionCatalog, lim: CommandLimits) -> Command:
    cmd = msg.get("cmd")
    if not isinstance(cmd, str) or cmd not in _FIELDS:
        shown = cmd if isinstance(cmd, str) else type(cmd).__name__
        hint = did_you_mean(cmd, _FIELDS) if isinstance(cmd, str) else ""
        raise CommandError(f"unknown command {shown!r} (known: {', '.join(COMMAND_NAMES)}){hint}")
    extra = sorted(set(msg) - _FIELDS[cmd] - {"id", "cmd"})
    if extra:
        allowed = ", ".join(sorted(_FIELDS[cmd])) or "none"
        raise CommandError(f"{cmd}: unknown field(s) {', '.join(extra)} (allowed: {allowed})")
    if cmd == "take_control":
        return TakeControl(
            force=_bool(msg.get("force", False), "force"),
            name=clean_text(msg.get("name", ""), "name", lim.max_name_chars, allow_empty=True),
        )
    if cmd == "release_control":
        return ReleaseControl()
    if cmd == "pause":
        return Pause()
    if cmd == "resume":
        return Resume()
    if cmd == "autonomy":
        level = msg.get("level")
        if level not in AUTONOMY_LEVELS:
            raise CommandError(f"autonomy level must be one of {', '.join(AUTONOMY_LEVELS)} (got {level!r})")
        deadline = msg.get("deadline_s")
        if deadline is not None:
            deadline = _number(deadline, "deadline_s")
            if not lim.min_deadline_s <= deadline <= lim.max_deadline_s:
                raise CommandError(
                    f"deadline_s must be between {lim.min_deadline_s:g} and {lim.max_deadline_s:g} seconds"
                )
        return SetAutonomy(level=level, deadline_s=deadline)
    if cmd == "decide":
        proposal, action = msg.get("proposal"), msg.get("action")
        if not isinstance(proposal, str) or not proposal or len(proposal) > 64:
            raise CommandError("decide: 'proposal' must be the id of the pending proposal")
        if not isinstance(action, str) or not action or len(action) > 200:
            raise CommandError("decide: 'action' must be the name of a candidate")
        return Decide(proposal=proposal, action=action)
    if cmd == "say":
        return Say(text=clean_text(msg.get("text"), "the text to say", lim.max_say_chars))
    if cmd == "action":
        name = msg.get("name")
        if not isinstance(name, str) or not name:
            raise CommandError("action: 'name' must be the name of an action")
        params = msg.get("params", {})
        if not isinstance(params, dict):
            raise CommandError(f"action {name!r}: 'params' must be an object")
        if len(json.dumps(params)) > lim.max_params_bytes:
            raise CommandError(
                f"action {name!r}: parameters too large (at most {lim.max_params_bytes} bytes)"
            )
        catalog.validate(name, params)
        return RunAction(name=name, params=params)
    if cmd == "stop":
        if msg.get("confirm") is not True:
            raise CommandError('stop: needs "confirm": true (stopping ends the talk)')
        return Stop()
    if cmd == "seek":
        return Seek(t=_number(msg.get("t"), "t"))
    if cmd == "ready":
        return Ready()
    return Ping()

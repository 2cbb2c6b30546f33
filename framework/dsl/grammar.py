"""The grammar of activity scripts, declared once.

Every key a script may contain is declared here: the top-level keys, the keys of a handler and
of a sub-activity, and each step kind with its options, each with its value type, whether it is
required, its default and a description. Two things are derived from this one description:

* the parser (:mod:`framework.dsl.parser`) takes its allowed and required keys, defaults,
  enumerations and bounds from it (its "unknown key ... (allowed: ...); did you mean ...?"
  messages list exactly these keys);
* :func:`framework.dsl.json_schema.build_schema` turns it into the JSON Schema that ``hri
  schema`` prints (for editors), adding the registered actions and the DSL event names.

Value types are JSON Schema (draft 2020-12) fragments; ``{"$ref": "#/$defs/NAME"}`` points at
one of :data:`SHARED_TYPES` (or at ``event_name``, ``action_name`` and ``adaptive_action``, which
the schema builder fills in from the registries).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: The script format version this framework reads (``version: "1"``).
FORMAT_VERSION = "1"
DEFAULT_ASK_TIMEOUT_S = 60.0
DEFAULT_WAIT_FOR_TIMEOUT_S = 60.0
DEFAULT_MAX_ITERATIONS = 1000
#: The largest ``repeat`` count written as a number.
MAX_REPEAT = DEFAULT_MAX_ITERATIONS * 100
#: The longest timeout a step may have.
MAX_TIMEOUT_S = 24 * 3600.0
#: Variable, handler, sub-activity and parameter names.
NAME_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
NAME_RE = re.compile(NAME_PATTERN)
LOG_LEVELS: tuple[str, ...] = ("debug", "info", "warning", "error")
HANDLER_MODES: tuple[str, ...] = ("interrupt", "parallel")


class _NoDefault:
    def __repr__(self) -> str:
        return "NO_DEFAULT"


#: The default of a key that has none.
NO_DEFAULT: Any = _NoDefault()


def ref(name: str) -> dict[str, Any]:
    """A JSON Schema reference to the shared type ``name``."""
    return {"$ref": f"#/$defs/{name}"}


def seconds(*, positive: bool) -> dict[str, Any]:
    """A duration in seconds: > 0 (or >= 0) and at most :data:`MAX_TIMEOUT_S`."""
    low = {"exclusiveMinimum": 0} if positive else {"minimum": 0}
    return {"type": "number", **low, "maximum": MAX_TIMEOUT_S}


#: Types used in several places; the schema has each once, under ``$defs``.
SHARED_TYPES: dict[str, dict[str, Any]] = {
    "steps": {"type": ["array", "null"], "items": ref("step"), "description": "a list of steps"},
    "identifier": {
        "type": "string",
        "pattern": NAME_PATTERN,
        "description": "a name: letters, digits and _, not starting with a digit",
    },
    "text": {
        "type": ["string", "number"],
        "description": 'text; {braces} hold template fields, e.g. "Hello {name}"',
    },
    "expression": {
        "type": ["string", "number", "boolean"],
        "description": "a condition/expression, e.g. perception.emotion.happy > 0.3 and round < 6",
    },
    "value": {"description": 'literal data, a {template} string, or {expr: "..."}'},
    "events": {
        "anyOf": [ref("event_name"), {"type": "array", "items": ref("event_name"), "minItems": 1}],
        "description": "an event name or a list of event names (see 'Events' in docs/dsl.md)",
    },
    "template_field": {
        "type": "string",
        "pattern": r"^\{[^{}]*\}$",
        "description": 'a single template field, e.g. "{pause}": its value\'s type is '
        "checked when the step runs",
    },
    "computed": {
        "anyOf": [
            ref("template_field"),
            {
                "type": "object",
                "required": ["expr"],
                "additionalProperties": False,
                "properties": {"expr": {"type": "string"}},
                "description": 'a computed value: {expr: "score + 1"}',
            },
        ]
    },
}


@dataclass(frozen=True)
class Key:
    """One key of a mapping in a script: its value type (a JSON Schema fragment), whether it
    is required, its default and what it means."""

    name: str
    type: Mapping[str, Any]
    description: str = ""
    required: bool = False
    default: Any = NO_DEFAULT


@dataclass(frozen=True)
class StepKind:
    """A step kind: the kind key (``say:``, ``loop:``, ...) and the options beside it."""

    name: str
    value: Key
    options: tuple[Key, ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        """Every key allowed on a step of this kind (``name`` first, then the kind)."""
        return (STEP_LABEL.name, self.name, *(k.name for k in self.options))

    def option(self, name: str) -> Key:
        return next(k for k in self.options if k.name == name)

    def default(self, name: str) -> Any:
        return self.option(name).default

    def required(self) -> tuple[str, ...]:
        """The options this kind requires (the kind key itself always is)."""
        return tuple(k.name for k in self.options if k.required)


def _names(keys: tuple[Key, ...]) -> tuple[str, ...]:
    return tuple(k.name for k in keys)


#: ``name:`` is allowed on every step.
STEP_LABEL = Key("name", {"type": "string"}, "a label shown in logs and in 'hri validate --tree'")

_STEPS = ref("steps")
_TIMEOUT_ASK = Key(
    "timeout",
    seconds(positive=True),
    "seconds of clock time before the round times out",
    default=DEFAULT_ASK_TIMEOUT_S,
)
_STORE = Key("store", ref("identifier"), "a script variable that receives the result")
_AS = Key("as", ref("identifier"), "the loop variable (default item)", default="item")

STEP_KINDS: tuple[StepKind, ...] = (
    StepKind("say", Key("say", ref("text"), "what the robot says (the 'say' action)", required=True)),
    StepKind(
        "ask",
        Key("ask", ref("text"), "a question; the user's answer is one round", required=True),
        (_TIMEOUT_ASK, Key("on_timeout", _STEPS, "steps that run when the round times out")),
    ),
    StepKind(
        "wait",
        Key(
            "wait",
            {"anyOf": [{"type": "number", "minimum": 0}, ref("template_field")]},
            "pause this many seconds of clock time (the 'wait' action)",
            required=True,
        ),
    ),
    StepKind(
        "wait_for",
        Key("wait_for", ref("events"), "wait for an event", required=True),
        (
            Key(
                "timeout",
                seconds(positive=True),
                "seconds before giving up",
                default=DEFAULT_WAIT_FOR_TIMEOUT_S,
            ),
            Key("where", ref("expression"), "a condition on the event ('event' holds its fields)"),
            Key("store", ref("identifier"), "a script variable that receives the event (null on timeout)"),
            Key("on_timeout", _STEPS, "steps that run when no event came in time"),
        ),
    ),
    StepKind(
        "decide",
        Key(
            "decide",
            {"type": ["null", "object"], "maxProperties": 0},
            "a decision point: the decision module picks an adaptive action "
            "(write '- decide:'; options go beside it)",
            required=True,
        ),
        (
            Key(
                "candidates",
                {"type": "array", "minItems": 1, "items": ref("adaptive_action")},
                "the adaptive actions to choose from (default: all)",
            ),
            _STORE,
        ),
    ),
    StepKind(
        "do",
        Key("do", ref("action_name"), "call a registered action by name", required=True),
        (
            Key("params", {"type": ["object", "null"]}, "the action's parameters"),
            Key(
                "timeout",
                seconds(positive=True),
                "seconds of clock time the action may take before the "
                "step fails (default: the action's own timeout, see docs/custom_actions.md)",
            ),
        ),
    ),
    StepKind(
        "set",
        Key(
            "set",
            {
                "type": "object",
                "minProperties": 1,
                "propertyNames": ref("identifier"),
                "additionalProperties": ref("value"),
            },
            "assign script variables",
            required=True,
        ),
    ),
    StepKind(
        "if",
        Key("if", ref("expression"), "a condition", required=True),
        (
            Key("then", _STEPS, "steps that run when the condition holds", required=True),
            Key("else", _STEPS, "steps that run otherwise"),
        ),
    ),
    StepKind(
        "loop",
        Key(
            "loop",
            {"anyOf": [{"type": "array"}, ref("expression")]},
            "for each item of a list (a literal list or an expression)",
            required=True,
        ),
        (_AS, Key("steps", _STEPS, "the loop body", required=True)),
    ),
    StepKind(
        "repeat",
        Key(
            "repeat",
            {
                "anyOf": [
                    {"type": "integer", "minimum": 0, "maximum": MAX_REPEAT},
                    {"type": ["string", "boolean"]},
                    {"type": "number", "not": {"type": "integer"}},
                ]
            },
            'how many times (a number or an expression, e.g. "{times}")',
            required=True,
        ),
        (
            Key("as", ref("identifier"), "the counter variable, 1..n (default item)", default="item"),
            Key("steps", _STEPS, "the loop body", required=True),
        ),
    ),
    StepKind(
        "while",
        Key("while", ref("expression"), "loop while this condition holds", required=True),
        (
            Key("steps", _STEPS, "the loop body", required=True),
            Key(
                "max_iterations",
                {"type": "integer", "minimum": 1},
                "stop (with a warning) after this many iterations",
                default=DEFAULT_MAX_ITERATIONS,
            ),
        ),
    ),
    StepKind(
        "run",
        Key("run", {"type": "string", "minLength": 1}, "a sub-activity name", required=True),
        (
            Key(
                "with",
                {"type": ["object", "null"], "additionalProperties": ref("value")},
                "the sub-activity's arguments",
            ),
        ),
    ),
    StepKind(
        "include",
        Key(
            "include",
            {"type": "string", "pattern": r"\S"},
            "run another script file's steps here (path relative to this file)",
            required=True,
        ),
    ),
    StepKind(
        "log",
        Key("log", ref("text"), "publish a log message (transcript, JSONL log)", required=True),
        (Key("level", {"enum": list(LOG_LEVELS)}, "the message's level", default="info"),),
    ),
)
STEP_KIND_BY_NAME: dict[str, StepKind] = {k.name: k for k in STEP_KINDS}
STEP_KIND_NAMES: tuple[str, ...] = tuple(STEP_KIND_BY_NAME)
#: A step may also be written as this bare string (``- decide``).
BARE_STEPS: tuple[str, ...] = ("decide",)

HANDLER: tuple[Key, ...] = (
    Key("name", ref("identifier"), "the handler's name (unique, also across included files)", required=True),
    Key("on", ref("events"), "the event(s) that trigger it", required=True),
    Key(
        "mode",
        {"enum": list(HANDLER_MODES)},
        "interrupt: run at the main flow's next step boundary; parallel: run at once beside it",
        default="interrupt",
    ),
    Key("when", ref("expression"), "a condition checked when the event arrives"),
    Key("once", {"type": "boolean"}, "at most once per talk", default=False),
    Key("steps", _STEPS, "the steps to run", required=True),
)
HANDLER_KEYS: tuple[str, ...] = _names(HANDLER)

ACTIVITY: tuple[Key, ...] = (
    Key("description", {"type": "string"}, "what the sub-activity does"),
    Key(
        "params",
        {
            "anyOf": [
                {"type": "array", "items": ref("identifier")},
                {"type": "object", "propertyNames": ref("identifier")},
            ]
        },
        "a list of required parameter names, or a mapping of name: default",
    ),
    Key("steps", _STEPS, "the sub-activity's steps", required=True),
)
ACTIVITY_KEYS: tuple[str, ...] = _names(ACTIVITY)

TOP_LEVEL: tuple[Key, ...] = (
    Key(
        "version",
        {"enum": [FORMAT_VERSION, int(FORMAT_VERSION), FORMAT_VERSION + ".0"]},
        "the script format version",
        required=True,
    ),
    Key("name", {"type": "string", "pattern": r"\S"}, "the activity's name", required=True),
    Key("description", {"type": "string"}, "what the activity does"),
    Key("metadata", {"type": "object"}, "free-form information (author, ...)"),
    Key(
        "variables",
        {"type": "object", "propertyNames": ref("identifier")},
        "script variables and their defaults (plain data)",
    ),
    Key("handlers", {"type": "array", "items": ref("handler")}, "reactions to events"),
    Key(
        "activities",
        {"type": "object", "propertyNames": ref("identifier"), "additionalProperties": ref("activity")},
        "named, reusable lists of steps (sub-activities)",
    ),
    Key("steps", _STEPS, "the main flow", required=True),
)
TOP_KEYS: tuple[str, ...] = _names(TOP_LEVEL)

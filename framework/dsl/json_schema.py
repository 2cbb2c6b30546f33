"""The JSON Schema (draft 2020-12) of activity scripts, generated from :mod:`framework.dsl.grammar`.

:func:`build_schema` is what ``hri schema`` prints for editors (the VS Code YAML extension or
any YAML language server): every step kind with its options, types, defaults and descriptions,
plus what is only known at run time: the registered actions (built-ins, entry-point plug-ins,
``--actions`` modules) with each action's parameter schema for ``do`` steps, and the DSL event
names. Nothing here is written by hand: a key added to the grammar is in the schema and in the
parser's checks at once.

The schema checks the structure; what needs the whole script (variables, sub-activity
arguments, recursion, include files) is checked by ``hri validate`` only.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from typing import Any

from framework.dsl.grammar import (
    ACTIVITY,
    BARE_STEPS,
    FORMAT_VERSION,
    HANDLER,
    NO_DEFAULT,
    SHARED_TYPES,
    STEP_KINDS,
    STEP_LABEL,
    TOP_LEVEL,
    Key,
    StepKind,
    ref,
)
from framework.dsl.script import dsl_event_types
from framework.interaction.action import ACTIONS
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def _key(key: Key) -> dict[str, Any]:
    out = copy.deepcopy(dict(key.type))
    if key.description and "description" not in out:
        out["description"] = key.description
    if key.default is not NO_DEFAULT:
        out["default"] = key.default
    return out


def _mapping(keys: Iterable[Key], **extra: Any) -> dict[str, Any]:
    keys = list(keys)
    out: dict[str, Any] = {"type": "object", **extra}
    required = [k.name for k in keys if k.required]
    if required:
        out["required"] = required
    out["properties"] = {k.name: _key(k) for k in keys}
    out["additionalProperties"] = False
    return out


def _step(kind: StepKind) -> dict[str, Any]:
    return _mapping(
        [STEP_LABEL, kind.value, *kind.options], title=f"{kind.name} step", description=kind.value.description
    )


def _computed(schema: Mapping[str, Any]) -> dict[str, Any]:
    """An action's parameter schema where each top-level parameter may also be computed at run
    time (a single template field or ``{expr: ...}``), as the validator allows."""
    out = copy.deepcopy(dict(schema))
    props = out.get("properties")
    if isinstance(props, dict):
        out["properties"] = {name: {"anyOf": [p, ref("computed")]} for name, p in props.items()}
    return out


def _do_params(name: str, parameters: Mapping[str, Any], description: str) -> dict[str, Any]:
    params = {**_computed(parameters), "description": description or f"parameters of '{name}'"}
    then: dict[str, Any] = {"properties": {"params": params}}
    if parameters.get("required"):
        then["required"] = ["params"]
    else:  # 'params:' left empty means no parameters
        then["properties"]["params"] = {"anyOf": [params, {"type": "null"}]}
    return {"if": {"properties": {"do": {"const": name}}, "required": ["do"]}, "then": then}


def build_schema(
    actions: Iterable[tuple[str, Mapping[str, Any], str]] | None = None, events: Iterable[str] | None = None
) -> dict[str, Any]:
    """The activity-script schema.

    ``actions`` are ``(name, parameter schema, description)`` (default: every registered
    action) and ``events`` the names ``on:`` and ``wait_for:`` accept (default: the DSL event
    names).
    """
    if actions is None:
        actions = [(name, cls.parameters, cls.description) for name, cls in ACTIONS.items()]
    if events is None:
        events = dsl_event_types()
    actions = sorted(actions, key=lambda a: a[0])
    defs: dict[str, Any] = copy.deepcopy(SHARED_TYPES)
    defs["step"] = {
        "anyOf": [*({"const": s} for s in BARE_STEPS), *(ref(f"{k.name}_step") for k in STEP_KINDS)]
    }
    for kind in STEP_KINDS:
        defs[f"{kind.name}_step"] = _step(kind)
    defs["do_step"]["allOf"] = [_do_params(name, params, desc) for name, params, desc in actions]
    defs["handler"] = _mapping(HANDLER, title="handler")
    defs["activity"] = {
        "anyOf": [{"type": "array", "items": ref("step")}, _mapping(ACTIVITY, title="sub-activity")]
    }
    defs["event_name"] = {
        "enum": sorted(events),
        "description": "an event name (see 'Events' in docs/dsl.md)",
    }
    defs["adaptive_action"] = {"enum": list(ADAPTIVE_ACTIONS), "description": "an adaptive action"}
    defs["action_name"] = {
        "enum": [a[0] for a in actions],
        "description": "a registered action ('hri actions' lists them)",
    }
    return {
        "$schema": SCHEMA_DIALECT,
        "title": "adaptive-hri activity script",
        "description": f"An activity script (format version {FORMAT_VERSION}); see docs/dsl.md. Generated "
        "by 'hri schema' from the loader's grammar, with the actions registered when it ran.",
        **_mapping(TOP_LEVEL),
        "$defs": defs,
    }

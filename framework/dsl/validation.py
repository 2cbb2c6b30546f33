"""Validating activity scripts before they run.

:func:`validate_file` returns *every* problem of a script (and of the files it includes),
sorted, each a :class:`~framework.core.errors.Problem` printed as ``FILE:LINE:COL: message``:

* YAML syntax, forbidden tags, alias bombs, too-deep nesting (:mod:`framework.core.yaml_source`);
* the format version, the structure, unknown keys and wrong types, include problems
  (:mod:`framework.dsl.parser`);
* action names (the :data:`~framework.interaction.action.ACTIONS` registry, including plug-ins) and each
  action's parameters against the JSON Schema the action declares: a schema error's path is
  mapped back to the exact ``line:col`` of the offending value, Rasa style;
* event names (``on:`` and ``wait_for:``) against the DSL event names
  (:func:`framework.dsl.script.dsl_event_types`);
* variable references in templates and conditions (declared ``variables``, ``set`` and
  ``store`` targets, built-ins, loop variables, activity parameters, ``event`` in handlers),
  including paths into built-ins such as ``perception.emotion.happy``;
* sub-activities: unknown names, wrong arguments, recursive calls; duplicate names;
  ``ask``/``decide`` in parallel handlers; adaptive action names in ``decide`` candidates.

Variable checking is flow-insensitive: a variable assigned by any ``set`` or ``store`` anywhere
counts as defined everywhere (its value before the assignment is then a run-time error).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import jsonschema

from framework.core.errors import Problem
from framework.core.events import EMOTIONS, GAZE_DIRECTIONS
from framework.core.finite import non_finite
from framework.core.registry import did_you_mean
from framework.core.yaml_source import PathKey
from framework.dsl.conditions import Expression, Reference
from framework.dsl.parser import scalar_location
from framework.dsl.script import (
    BUILTIN_VARIABLES,
    LAST_ROUND_KEYS,
    LOOP_KEYS,
    PERCEPTION_KEYS,
    ActivityScript,
    AskStep,
    DecideStep,
    DoStep,
    Handler,
    IfStep,
    LoopStep,
    RunStep,
    SayStep,
    SetStep,
    Step,
    WaitForStep,
    WaitStep,
    dsl_event_types,
    walk_steps,
)
from framework.dsl.templates import Template
from framework.interaction.action import ACTIONS
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, ExpressiveState

#: Fields every event exposes to scripts besides its own (``event.type`` etc.).
EVENT_META_KEYS: tuple[str, ...] = ("type", "topic", "time")


@lru_cache(maxsize=256)
def _validator_for(action: str, schema_json: str) -> jsonschema.protocols.Validator:
    schema = json.loads(schema_json)
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


@dataclass(frozen=True)
class ParameterProblem:
    """One way an action's parameters do not fit its JSON Schema."""

    #: The message, as ``hri validate`` prints it after the location:
    #: ``action 'look_at': parameter 'yaw': 5 is greater than the maximum of 2.1``.
    message: str
    #: Where in the parameters (``("yaw",)``; empty for the parameters as a whole).
    path: tuple[str | int, ...] = ()
    #: The name of an unknown parameter (an ``additionalProperties`` error), else None.
    unknown: str | None = None


def action_validator(name: str, schema: dict[str, Any]) -> jsonschema.protocols.Validator:
    """The (cached) validator of action ``name``'s parameter ``schema``; raises
    :class:`jsonschema.SchemaError` for an invalid schema."""
    return _validator_for(name, json.dumps(schema, sort_keys=True, default=str))


def unknown_action(name: str, known: list[str]) -> str:
    """The message for an action name that is not registered (``known`` are the registered ones)."""
    return (
        f"unknown action '{name}'{did_you_mean(name, known)} "
        f"(registered: {', '.join(known) or 'none'}; see 'hri actions')"
    )


def parameter_problems(
    name: str, validator: jsonschema.protocols.Validator, params: dict[str, Any]
) -> list[ParameterProblem]:
    """Every problem of ``params`` for action ``name`` (:func:`action_validator`), in a stable
    order, worded as script validation words them (also used for operator input)."""
    out: list[ParameterProblem] = []
    # JSON Schema bounds do not catch NaN (every comparison with it is false); neither JSON nor
    # a robot has a use for a non-finite number, so each is a problem of its own
    bad = dict(non_finite(params))
    for rel, value in bad.items():
        where = ".".join(str(x) for x in rel)
        msg = f"parameter '{where}': {value} is not a finite number"
        out.append(ParameterProblem(f"action '{name}': {msg}", rel))
    for err in sorted(validator.iter_errors(params), key=lambda e: [str(x) for x in e.absolute_path]):
        rel = tuple(err.absolute_path)
        if rel in bad:
            continue
        unknown = None
        if err.validator == "required":
            msg = f"missing required parameter {err.message.split(' is a required')[0]}"
        elif err.validator == "additionalProperties":
            extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
            allowed = ", ".join(err.schema.get("properties", {})) or "none"
            msg = f"unknown parameter '{extra[0]}' (allowed: {allowed})" + did_you_mean(
                extra[0], err.schema.get("properties", {})
            )
            unknown = extra[0]
        else:
            where = ".".join(str(x) for x in rel)
            msg = f"parameter '{where}': {err.message}" if where else err.message
        out.append(ParameterProblem(f"action '{name}': {msg}", rel, unknown))
    return out


@dataclass
class _Ctx:
    """Where a step list sits: its file, its local names and handler information."""

    script: ActivityScript
    locals: frozenset[str] = frozenset()
    events: tuple[str, ...] | None = None  # set inside handlers / wait_for where
    parallel: bool = False
    in_loop: bool = False


class _Checker:
    def __init__(self, root: ActivityScript) -> None:
        self.root = root
        self.problems: list[Problem] = []
        self.registry = ACTIONS
        self.events = dsl_event_types()
        self.by_file: dict[str, ActivityScript] = {root.file: root}
        for s in root.includes.values():
            self.by_file.setdefault(s.file, s)
        self.globals = set(BUILTIN_VARIABLES) | set(root.variables)
        for s in self._scripts():
            for step in s.walk():
                if isinstance(step, SetStep):
                    self.globals |= set(step.assignments)
                elif isinstance(step, WaitForStep | DecideStep) and step.store:
                    self.globals.add(step.store)

    def _scripts(self) -> list[ActivityScript]:
        return [self.root, *self.root.includes.values()]

    def script_of(self, file: str) -> ActivityScript:
        return self.by_file.get(file, self.root)

    def add(self, script: ActivityScript, path: PathKey, message: str, *, key: bool = False) -> None:
        if script.source is None:  # pragma: no cover - loaded scripts always have a source
            self.problems.append(Problem(script.file, 1, 1, message))
        else:
            self.problems.append(script.source.problem(path, message, key=key))

    # -- entry
    def check(self) -> list[Problem]:
        for s in self._scripts():
            if s.source is not None and isinstance(s.source.data, dict):
                for k in s.source.data.get("variables", {}) or {}:
                    if k in BUILTIN_VARIABLES or k in ("loop", "event"):
                        self.add(
                            s, ("variables", k), f"variable name '{k}' is reserved for a built-in", key=True
                        )
            self.steps(s.steps, _Ctx(s))
        for h in self.root.handlers:
            self.handler(h)
        for a in self.root.activities.values():
            s = self.script_of(a.loc.file)
            self.steps(a.steps, _Ctx(s, locals=frozenset(a.params)))
        self.run_cycles()
        return self.problems

    def handler(self, h: Handler) -> None:
        s = self.script_of(h.loc.file)
        known = [e for e in h.events if e in self.events]
        for i, e in enumerate(h.events):
            if e not in self.events:
                path: PathKey = (
                    (*h.path, "on")
                    if len(h.events) == 1 and isinstance(_raw(s, (*h.path, "on")), str)
                    else (*h.path, "on", i)
                )
                self.add(
                    s,
                    path,
                    f"unknown event '{e}'{did_you_mean(e, self.events)} (see 'Events' in docs/dsl.md)",
                )
        ctx = _Ctx(
            s,
            locals=frozenset({"event"}),
            events=tuple(known) if len(known) == len(h.events) else (),
            parallel=h.mode == "parallel",
        )
        if h.when is not None:
            self.expr(ctx, (*h.path, "when"), h.when)
        self.steps(h.steps, ctx)

    def steps(self, steps: Iterable[Step], ctx: _Ctx) -> None:
        for step in steps:
            self.step(step, ctx)

    def step(self, step: Step, ctx: _Ctx) -> None:
        s, p = ctx.script, step.path
        for suffix, e in step.expressions():
            if isinstance(step, LoopStep) and suffix == ("repeat",) and self.not_a_count(s, p, e, ctx):
                continue
            where_ctx = ctx
            if isinstance(step, WaitForStep) and suffix == ("where",):
                where_ctx = dataclasses.replace(
                    ctx,
                    locals=ctx.locals | {"event"},
                    events=tuple(x for x in step.events if x in self.events),
                )
            self.expr(where_ctx, (*p, *suffix), e)
        if ctx.parallel and isinstance(step, AskStep | DecideStep):
            self.add(
                s,
                p,
                f"'{step.kind}' steps are not allowed in parallel handlers (rounds and "
                "decisions belong to the main flow; use mode: interrupt)",
            )
        match step:
            case SayStep() | AskStep():
                self.action(s, step.kind, {"text": step.text.source}, {"text": (*p, step.kind)}, p)
            case WaitStep():
                self.action(s, "wait", {"seconds": step.seconds}, {"seconds": (*p, "wait")}, p)
            case DoStep():
                self.action(
                    s,
                    step.action,
                    step.params,
                    {k: (*p, "params", k) for k in step.params},
                    (*p, "do"),
                    params_path=(*p, "params"),
                )
            case WaitForStep():
                for i, ev in enumerate(step.events):
                    if ev not in self.events:
                        path: PathKey = (
                            (*p, "wait_for")
                            if len(step.events) == 1 and isinstance(_raw(s, (*p, "wait_for")), str)
                            else (*p, "wait_for", i)
                        )
                        self.add(
                            s,
                            path,
                            f"unknown event '{ev}'{did_you_mean(ev, self.events)} "
                            "(see 'Events' in docs/dsl.md)",
                        )
                self.assign_target(s, (*p, "store"), step.store, ctx)
                self.steps(step.on_timeout, ctx)
            case DecideStep():
                for i, c in enumerate(step.candidates):
                    if c not in ADAPTIVE_ACTIONS:
                        self.add(
                            s,
                            (*p, "candidates", i),
                            f"unknown adaptive action '{c}'{did_you_mean(c, ADAPTIVE_ACTIONS)} "
                            f"(expected one of: {', '.join(ADAPTIVE_ACTIONS)})",
                        )
                self.assign_target(s, (*p, "store"), step.store, ctx)
            case SetStep():
                for k in step.assignments:
                    self.assign_target(s, (*p, "set", k), k, ctx, key=True)
            case IfStep():
                self.steps(step.then, ctx)
                self.steps(step.otherwise, ctx)
            case LoopStep():
                names = {"loop"} | ({step.var} if step.over is not None or step.times is not None else set())
                self.steps(step.steps, dataclasses.replace(ctx, locals=ctx.locals | names, in_loop=True))
            case RunStep():
                self.run(s, step)
        if isinstance(step, AskStep):
            self.steps(step.on_timeout, ctx)

    def not_a_count(self, s: ActivityScript, p: PathKey, e: Template | Expression, ctx: _Ctx) -> bool:
        """Report ``repeat: three`` (a word that names no variable) as the number it should be."""
        if not isinstance(e, Expression) or e.source.strip().startswith("{"):
            return False
        word = e.source.strip()
        refs = e.references()
        if len(refs) != 1 or refs[0].path or refs[0].root != word or not self.reference(refs[0], ctx):
            return False
        self.add(
            s,
            (*p, "repeat"),
            f"'repeat' expects a number (or an expression), got {word!r}, which "
            f"names no variable{did_you_mean(word, self.globals | ctx.locals)}",
        )
        return True

    # -- actions and their parameter schemas
    def action(
        self,
        s: ActivityScript,
        name: str,
        params: dict[str, Any],
        param_paths: dict[str, PathKey],
        name_path: PathKey,
        params_path: PathKey | None = None,
    ) -> None:
        if name not in self.registry:
            self.add(s, name_path, unknown_action(name, list(self.registry)))
            return
        cls = self.registry.get(name)
        schema = dict(cls.parameters)
        instance, relaxed = _static_instance(params)
        if relaxed:  # templated values are only known at run time: accept any type there
            props = dict(schema.get("properties", {}))
            for k in relaxed:
                props[k] = {}
            schema["properties"] = props
        try:
            validator = action_validator(name, schema)
        except jsonschema.SchemaError as exc:
            self.add(s, name_path, f"action '{name}' declares an invalid parameter schema: {exc.message}")
            return
        base = params_path if params_path is not None else name_path
        for problem in parameter_problems(name, validator, instance):
            rel, key = problem.path, False
            if rel and rel[0] in param_paths:
                path: PathKey = (*param_paths[str(rel[0])], *rel[1:])
            else:
                path = base
            if problem.unknown is not None and problem.unknown in param_paths:
                path, key = param_paths[problem.unknown], True
            self.add(s, path, problem.message, key=key)

    # -- sub-activities
    def run(self, s: ActivityScript, step: RunStep) -> None:
        act = self.root.activities.get(step.activity)
        if act is None:
            known = list(self.root.activities)
            self.add(
                s,
                (*step.path, "run"),
                f"unknown sub-activity '{step.activity}'"
                f"{did_you_mean(step.activity, known)} "
                f"(defined: {', '.join(known) or 'none'})",
            )
            return
        for k in step.args:
            if k not in act.params:
                self.add(
                    s,
                    (*step.path, "with", k),
                    f"sub-activity '{act.name}' has no parameter '{k}' "
                    f"(parameters: {', '.join(act.params) or 'none'})",
                    key=True,
                )
        for k in act.required:
            if k not in step.args:
                self.add(s, step.path, f"run {act.name}: missing argument '{k}' (write with: {{{k}: ...}})")

    def run_cycles(self) -> None:
        calls: dict[str, list[RunStep]] = {}
        for name, act in self.root.activities.items():
            calls[name] = [st for st in walk_steps(act.steps) if isinstance(st, RunStep)]
        reported: set[frozenset[str]] = set()

        def visit(name: str, chain: list[str]) -> None:
            for st in calls.get(name, []):
                if st.activity in chain:
                    cyc = chain[chain.index(st.activity) :]
                    k = frozenset(cyc)
                    if k not in reported:
                        reported.add(k)
                        self.add(
                            self.script_of(st.loc.file),
                            (*st.path, "run"),
                            f"sub-activity '{st.activity}' calls itself "
                            f"({' -> '.join([*cyc, st.activity])}); recursion is not allowed",
                        )
                elif st.activity in calls:
                    visit(st.activity, [*chain, st.activity])

        for name in calls:
            visit(name, [name])

    # -- variables
    def assign_target(
        self, s: ActivityScript, path: PathKey, name: str | None, ctx: _Ctx, *, key: bool = False
    ) -> None:
        if name is None:
            return
        if name in BUILTIN_VARIABLES:
            self.add(s, path, f"cannot assign built-in variable '{name}'", key=key)
        elif name in ctx.locals:
            self.add(
                s,
                path,
                f"cannot assign '{name}': it is a read-only local "
                "(loop variable, activity parameter or event)",
                key=key,
            )

    def expr(self, ctx: _Ctx, path: PathKey, e: Template | Expression) -> None:
        refs: list[tuple[Reference, int]]
        if isinstance(e, Template):
            refs, text = e.references(), e.source
        else:
            refs, text = [(r, r.offset) for r in e.references()], e.source
        for ref, offset in refs:
            msg = self.reference(ref, ctx)
            if msg:
                src = ctx.script
                if src.source is None:  # pragma: no cover
                    continue
                loc = scalar_location(src.source, src.lines, path, offset, ref.root)
                self.problems.append(Problem(loc.file, loc.line, loc.col, msg))
        del text

    def reference(self, ref: Reference, ctx: _Ctx) -> str | None:
        root, path = ref.root, ref.path
        if root in ctx.locals:
            if root == "event" and ctx.events and path and isinstance(path[0], str):
                fields: set[str] = set(EVENT_META_KEYS)
                for e in ctx.events:
                    fields |= {f.name for f in dataclasses.fields(self.events[e])}
                if path[0] not in fields:
                    return (
                        f"event {' | '.join(ctx.events)} has no field '{path[0]}'"
                        f"{did_you_mean(path[0], fields)} (fields: {', '.join(sorted(fields))})"
                    )
            if root == "loop" and path and path[0] not in LOOP_KEYS and "loop" not in self.globals:
                return f"'loop' has no key '{path[0]}' (keys: {', '.join(LOOP_KEYS)})"
            return None
        if root not in self.globals:
            if root == "event":
                return "'event' is only available in handlers and in wait_for 'where' conditions"
            if root == "loop":
                return "'loop' is only available inside loop, repeat and while steps"
            return f"undefined variable '{root}'{did_you_mean(root, self.globals | ctx.locals)}"
        if root in self.root.variables:
            return None
        if root == "perception" and path:
            k = path[0]
            if k not in PERCEPTION_KEYS:
                return (
                    f"perception has no key '{k}'{did_you_mean(str(k), PERCEPTION_KEYS)} "
                    f"(keys: {', '.join(PERCEPTION_KEYS)})"
                )
            if k in ("emotion", "gaze") and len(path) > 1:
                names = EMOTIONS if k == "emotion" else GAZE_DIRECTIONS
                if path[1] not in names:
                    return (
                        f"unknown {k} '{path[1]}' in perception.{k}{did_you_mean(str(path[1]), names)} "
                        f"(one of: {', '.join(names)})"
                    )
        if root == "robot" and path:
            fields_r = [f.name for f in dataclasses.fields(ExpressiveState)]
            if path[0] not in fields_r:
                return (
                    f"robot has no key '{path[0]}'{did_you_mean(str(path[0]), fields_r)} "
                    f"(keys: {', '.join(fields_r)})"
                )
        if root == "last_round" and path and path[0] not in LAST_ROUND_KEYS:
            return f"last_round has no key '{path[0]}' (keys: {', '.join(LAST_ROUND_KEYS)})"
        return None


def _raw(script: ActivityScript, path: PathKey) -> Any:
    """The raw YAML value at ``path`` (None if absent)."""
    v: Any = script.source.data if script.source is not None else None
    for k in path:
        try:
            v = v[k]
        except (KeyError, IndexError, TypeError):
            return None
    return v


def _static_instance(params: dict[str, Any]) -> tuple[dict[str, Any], set[str]]:
    """Params as JSON data for schema validation, and the keys whose value is only known at
    run time (a single-field template or an expression)."""
    out: dict[str, Any] = {}
    relaxed: set[str] = set()

    def plain(v: Any) -> Any:
        if isinstance(v, Template):
            return v.source
        if isinstance(v, Expression):
            return v.source
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, list):
            return [plain(x) for x in v]
        return v

    for k, v in params.items():
        if (isinstance(v, Template) and v.single_field is not None) or isinstance(v, Expression):
            relaxed.add(k)
        out[k] = plain(v)
    return out, relaxed


def check_script(script: ActivityScript) -> list[Problem]:
    """The semantic checks of a structurally loaded script (see the module docs)."""
    return sorted(set(_Checker(script).check()))

"""Loading activity scripts: YAML -> :class:`~framework.dsl.script.ActivityScript`.

:func:`parse_script` reads a file through :func:`framework.core.yaml_source.load_yaml` (safe,
bounded, positions for every node), checks the format version and the structure (step kinds,
keys, types), resolves ``include`` steps (relative to the including file, each file loaded
once, cycles reported), merges the included files' sub-activities, handlers and variable
defaults into the root script, and collects *every* problem it finds instead of stopping at
the first. :func:`load_script` additionally runs the semantic checks of
:mod:`framework.dsl.validation` (actions and their parameters, events, variable references) and
raises one :class:`~framework.core.errors.ValidationError` listing all problems.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from framework.core.errors import Problem, ValidationError
from framework.core.registry import did_you_mean
from framework.core.yaml_source import LoadedYaml, PathKey, load_yaml, yaml_number_hint
from framework.dsl.conditions import Expression, ExpressionError
from framework.dsl.grammar import (
    ACTIVITY_KEYS,
    FORMAT_VERSION,
    HANDLER,
    HANDLER_KEYS,
    HANDLER_MODES,
    LOG_LEVELS,
    MAX_REPEAT,
    MAX_TIMEOUT_S,
    NAME_RE,
    STEP_KIND_BY_NAME,
    STEP_KIND_NAMES,
    TOP_KEYS,
    StepKind,
)
from framework.dsl.script import (
    ActivityScript,
    AskStep,
    DecideStep,
    DoStep,
    Handler,
    IfStep,
    IncludeStep,
    Location,
    LogStep,
    LoopStep,
    RunStep,
    SayStep,
    SetStep,
    Step,
    SubActivity,
    WaitForStep,
    WaitStep,
)
from framework.dsl.templates import Template, TemplateError

MAX_INCLUDE_DEPTH = 16
#: What an included file must be named (a script is YAML; nothing else is read through include).
SCRIPT_SUFFIXES = (".yaml", ".yml")


def type_name(v: Any) -> str:
    """The YAML-ish name of a value's type, for messages."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, int | float):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "list"
    if isinstance(v, dict):
        return "mapping"
    return type(v).__name__


def scalar_location(source: LoadedYaml, lines: list[str], path: PathKey, offset: int, probe: str) -> Location:
    """The position of character ``offset`` inside the string scalar at ``path``.

    Exact for single-line plain and quoted scalars (the ``probe`` text must be found at the
    computed column); otherwise the scalar's own position.
    """
    line, col = source.position(path)
    if 1 <= line <= len(lines) and probe:
        text = lines[line - 1]
        start = col - 1
        if start < len(text) and text[start] in "\"'":
            start += 1
        at = start + offset
        if text[at : at + len(probe)] == probe:
            return Location(source.file, line, at + 1)
    return Location(source.file, line, col)


_HANDLER_DEFAULTS: dict[str, Any] = {k.name: k.default for k in HANDLER}


def _kind(name: str) -> StepKind:
    return STEP_KIND_BY_NAME[name]


class _Loader:
    """Loads a root script and its includes, sharing one cache and one problem list."""

    def __init__(self) -> None:
        self.cache: dict[str, ActivityScript | None] = {}
        self.problems: list[Problem] = []

    def load(self, display: str, stack: tuple[str, ...]) -> ActivityScript | None:
        resolved = str(Path(display).resolve())
        if resolved in self.cache:
            return self.cache[resolved]
        try:
            loaded = load_yaml(display)
        except ValidationError as exc:
            self.problems += exc.problems
            self.cache[resolved] = None
            return None
        try:
            lines = Path(display).read_text(encoding="utf-8").splitlines()
        except OSError:  # pragma: no cover - load_yaml just read it
            lines = []
        script = _FileParser(self, loaded, lines, (*stack, resolved)).parse()
        self.cache[resolved] = script
        return script


class _FileParser:
    """Parses one file's document into an :class:`ActivityScript` (problems go to the loader)."""

    def __init__(self, loader: _Loader, source: LoadedYaml, lines: list[str], stack: tuple[str, ...]) -> None:
        self.loader = loader
        self.src = source
        self.lines = lines
        self.stack = stack
        self.file = source.file

    # -- problems and positions
    def loc(self, path: PathKey, *, key: bool = False) -> Location:
        line, col = self.src.position(path, key=key)
        return Location(self.file, line, col)

    def err(self, path: PathKey, message: str, *, key: bool = False) -> None:
        self.loader.problems.append(self.src.problem(path, message, key=key))

    def err_at(self, loc: Location, message: str) -> None:
        self.loader.problems.append(Problem(loc.file, loc.line, loc.col, message))

    # -- the document
    def parse(self) -> ActivityScript | None:
        data = self.src.data
        if not isinstance(data, dict):
            self.err(
                (),
                f"an activity script must be a mapping with 'version', 'name' and 'steps', "
                f"got a {type_name(data)}",
            )
            return None
        if data and not any(k in TOP_KEYS for k in data):  # not a script: echo none of its content
            self.err((), f"not an activity script: none of the keys {', '.join(TOP_KEYS)}")
            return None
        for k in data:
            if k not in TOP_KEYS:
                self.err(
                    (k,),
                    f"unknown top-level key '{k}' (allowed: {', '.join(TOP_KEYS)})"
                    f"{did_you_mean(k, TOP_KEYS)}",
                    key=True,
                )
        version = self._version(data)
        name = data.get("name")
        if "name" not in data:
            self.err((), "missing required field 'name'")
            name = Path(self.file).stem
        elif not isinstance(name, str) or not name.strip():
            self.err(("name",), f"'name' must be a non-empty string, got {type_name(name)}")
            name = Path(self.file).stem
        description = data.get("description", "")
        if not isinstance(description, str):
            self.err(("description",), f"'description' must be a string, got {type_name(description)}")
            description = ""
        metadata = data.get("metadata", {})
        if not isinstance(metadata, dict):
            self.err(("metadata",), f"'metadata' must be a mapping, got {type_name(metadata)}")
            metadata = {}
        variables = self._variables(data.get("variables", {}))
        script = ActivityScript(
            file=self.file,
            name=str(name),
            version=version,
            description=description,
            metadata=dict(metadata),
            variables=variables,
            loc=self.loc(()),
            source=self.src,
            lines=self.lines,
        )
        script.handlers = self._handlers(data.get("handlers", []))
        script.activities = self._activities(data.get("activities", {}))
        if "steps" not in data:
            self.err((), "missing required field 'steps'")
        else:
            script.steps = self.steps(data["steps"], ("steps",))
        return script

    def _version(self, data: dict[str, Any]) -> str:
        if "version" not in data:
            self.err(
                (),
                f"missing required field 'version' (the script format version, "
                f'write: version: "{FORMAT_VERSION}")',
            )
            return FORMAT_VERSION
        v = data["version"]
        text = str(v) if isinstance(v, int | str) and not isinstance(v, bool) else None
        if text is None:
            self.err(("version",), f"'version' must be \"{FORMAT_VERSION}\", got {type_name(v)}")
            return FORMAT_VERSION
        if text.strip() not in (FORMAT_VERSION, FORMAT_VERSION + ".0"):
            self.err(
                ("version",),
                f"unsupported script format version '{text}' (this framework reads version {FORMAT_VERSION})",
            )
        return FORMAT_VERSION

    def _variables(self, v: Any) -> dict[str, Any]:
        if not isinstance(v, dict):
            self.err(("variables",), f"'variables' must be a mapping of name: value, got {type_name(v)}")
            return {}
        out: dict[str, Any] = {}
        for k, val in v.items():
            if not isinstance(k, str) or not NAME_RE.match(k):
                self.err(
                    ("variables", k),
                    f"invalid variable name {k!r} (letters, digits and _; not starting with a digit)",
                    key=True,
                )
                continue
            out[k] = val
        return out

    def _handlers(self, v: Any) -> list[Handler]:
        if not isinstance(v, list):
            self.err(("handlers",), f"'handlers' must be a list, got {type_name(v)}")
            return []
        out: list[Handler] = []
        for i, h in enumerate(v):
            p: PathKey = ("handlers", i)
            if not isinstance(h, dict):
                self.err(p, f"a handler must be a mapping with 'name', 'on' and 'steps', got {type_name(h)}")
                continue
            if True in h and "on" not in h:  # YAML 1.1 reads a bare `on` key as the boolean true
                h = self._rename_key(h, p, True, "on")
            for k in h:
                if k not in HANDLER_KEYS:
                    self.err(
                        (*p, k),
                        f"unknown key '{k}' in handler (allowed: {', '.join(HANDLER_KEYS)})"
                        f"{did_you_mean(k, HANDLER_KEYS)}",
                        key=True,
                    )
            name = h.get("name")
            if not isinstance(name, str) or not NAME_RE.match(name):
                if "name" not in h:
                    self.err(p, "handler is missing required field 'name'")
                else:
                    self.err((*p, "name"), f"handler name must be an identifier, got {name!r}")
                name = f"handler_{i}"
            events: tuple[str, ...] = ()
            on = h.get("on")
            if "on" not in h:
                self.err(p, f"handler '{name}' is missing required field 'on' (the event name)")
            elif isinstance(on, str):
                events = (on,)
            elif isinstance(on, list) and on and all(isinstance(e, str) for e in on):
                events = tuple(on)
            else:
                self.err(
                    (*p, "on"), f"'on' must be an event name or a list of event names, got {type_name(on)}"
                )
            mode = h.get("mode", _HANDLER_DEFAULTS["mode"])
            if mode not in HANDLER_MODES:
                self.err(
                    (*p, "mode"), f"handler mode must be one of {', '.join(HANDLER_MODES)}, got {mode!r}"
                )
                mode = _HANDLER_DEFAULTS["mode"]
            once = h.get("once", _HANDLER_DEFAULTS["once"])
            if not isinstance(once, bool):
                self.err((*p, "once"), f"'once' must be true or false, got {type_name(once)}")
                once = _HANDLER_DEFAULTS["once"]
            when = self.expression(h["when"], (*p, "when"), "condition") if "when" in h else None
            steps: list[Step] = []
            if "steps" not in h:
                self.err(p, f"handler '{name}' is missing required field 'steps'")
            else:
                steps = self.steps(h["steps"], (*p, "steps"))
            out.append(
                Handler(
                    name=name,
                    events=events,
                    loc=self.loc(p),
                    path=p,
                    steps=steps,
                    mode=str(mode),
                    when=when,
                    once=once,
                )
            )
        return out

    def _rename_key(self, d: dict[Any, Any], p: PathKey, old: Any, new: str) -> dict[Any, Any]:
        """Rename key ``old`` of the mapping at ``p`` (keeping order and positions)."""
        out = {(new if k is old else k): v for k, v in d.items()}
        n = len(p)
        for table in (self.src.positions, self.src.key_positions):
            for path in [q for q in table if len(q) > n and q[:n] == p and q[n] is old]:
                table[(*p, new, *path[n + 1 :])] = table[path]
        return out

    def _activities(self, v: Any) -> dict[str, SubActivity]:
        if not isinstance(v, dict):
            self.err(("activities",), f"'activities' must be a mapping of name: steps, got {type_name(v)}")
            return {}
        out: dict[str, SubActivity] = {}
        for name, body in v.items():
            p: PathKey = ("activities", name)
            if not isinstance(name, str) or not NAME_RE.match(name):
                self.err(p, f"sub-activity name must be an identifier, got {name!r}", key=True)
                continue
            params: dict[str, Any] = {}
            required: list[str] = []
            steps_val: Any
            steps_path: PathKey
            if isinstance(body, list):
                steps_val, steps_path = body, p
            elif isinstance(body, dict):
                for k in body:
                    if k not in ACTIVITY_KEYS:
                        self.err(
                            (*p, k),
                            f"unknown key '{k}' in sub-activity '{name}' (allowed: "
                            f"{', '.join(ACTIVITY_KEYS)}){did_you_mean(k, ACTIVITY_KEYS)}",
                            key=True,
                        )
                raw = body.get("params", [])
                if isinstance(raw, list) and all(isinstance(x, str) for x in raw):
                    required = list(raw)
                    params = {x: None for x in raw}
                elif isinstance(raw, dict):
                    params = dict(raw)
                else:
                    self.err(
                        (*p, "params"),
                        "'params' must be a list of names or a mapping of "
                        f"name: default, got {type_name(raw)}",
                    )
                for pn in params:
                    if not isinstance(pn, str) or not NAME_RE.match(pn):
                        self.err((*p, "params"), f"invalid parameter name {pn!r}")
                if "steps" not in body:
                    self.err(p, f"sub-activity '{name}' is missing required field 'steps'")
                steps_val, steps_path = body.get("steps", []), (*p, "steps")
            else:
                self.err(
                    p,
                    f"sub-activity '{name}' must be a list of steps or a mapping with 'steps', "
                    f"got {type_name(body)}",
                )
                continue
            out[name] = SubActivity(
                name=name,
                loc=self.loc(p, key=True),
                path=p,
                params=params,
                required=tuple(required),
                steps=self.steps(steps_val, steps_path),
            )
        return out

    # -- steps
    def steps(self, v: Any, path: PathKey) -> list[Step]:
        if v is None:
            return []
        if not isinstance(v, list):
            self.err(path, f"expected a list of steps, got {type_name(v)}")
            return []
        out: list[Step] = []
        for i, raw in enumerate(v):
            step = self.step(raw, (*path, i))
            if step is not None:
                out.append(step)
        return out

    def step(self, raw: Any, p: PathKey) -> Step | None:
        if isinstance(raw, str) and raw == "decide":
            return DecideStep(loc=self.loc(p), path=p)
        if not isinstance(raw, dict):
            hint = f" (write '- say: {raw}')" if isinstance(raw, str) else ""
            self.err(p, f"a step must be a mapping such as '- say: Hello', got {type_name(raw)}{hint}")
            return None
        kinds = [k for k in raw if k in STEP_KIND_BY_NAME]
        if not kinds:
            other = [k for k in raw if k != "name"]
            if other:
                k = other[0]
                self.err(
                    (*p, k),
                    f"unknown step kind '{k}' (expected one of: {', '.join(STEP_KIND_NAMES)})"
                    f"{did_you_mean(k, STEP_KIND_NAMES)}",
                    key=True,
                )
            else:
                self.err(p, f"step has no kind (expected one of: {', '.join(STEP_KIND_NAMES)})")
            return None
        if len(kinds) > 1:
            self.err(
                (*p, kinds[1]),
                f"step has several kinds ({', '.join(kinds)}): write one step per list item",
                key=True,
            )
            return None
        kind = kinds[0]
        allowed = STEP_KIND_BY_NAME[kind].keys
        for k in raw:
            if k not in allowed:
                opts = ", ".join(a for a in allowed if a != kind)
                self.err(
                    (*p, k),
                    f"unknown key '{k}' in {kind} step (allowed: {opts}){did_you_mean(k, allowed)}",
                    key=True,
                )
        label = raw.get("name")
        if label is not None and not isinstance(label, str):
            self.err((*p, "name"), f"step 'name' must be a string, got {type_name(label)}")
            label = None
        step = _STEP_PARSERS[kind](self, raw, p, self.loc(p))
        if step is not None:
            step.label = label
            step.path = p
        return step

    # -- value helpers
    def template(self, v: Any, path: PathKey, what: str) -> Template | None:
        if isinstance(v, bool) or v is None or not isinstance(v, str | int | float):
            self.err(path, f"{what} must be a string, got {type_name(v)}")
            return None
        text = str(v)
        try:
            return Template.parse(text)
        except TemplateError as exc:
            self.err_at(
                scalar_location(self.src, self.lines, path, exc.offset, text[exc.offset : exc.offset + 1]),
                exc.message,
            )
            return None

    def expression(self, v: Any, path: PathKey, what: str) -> Expression | None:
        if isinstance(v, bool):
            return Expression.parse("true" if v else "false")
        if isinstance(v, int | float):
            return Expression.parse(repr(v))
        if not isinstance(v, str):
            self.err(path, f"{what} must be an expression string, got {type_name(v)}")
            return None
        try:
            return Expression.parse(v)
        except ExpressionError as exc:
            self.err_at(
                scalar_location(self.src, self.lines, path, exc.offset, v[exc.offset : exc.offset + 1]),
                f"invalid {what} {v.strip()!r}: {exc.message}",
            )
            return None

    def value(self, v: Any, path: PathKey) -> Any:
        """Data with templates for strings and ``{expr: "..."}`` for computed values."""
        if isinstance(v, str):
            return self.template(v, path, "value")
        if isinstance(v, dict):
            if set(v) == {"expr"}:
                return self.expression(v["expr"], (*path, "expr"), "expression")
            return {k: self.value(x, (*path, k)) for k, x in v.items()}
        if isinstance(v, list):
            return [self.value(x, (*path, i)) for i, x in enumerate(v)]
        return v

    def number(
        self, raw: dict[str, Any], key: str, p: PathKey, kind: StepKind, *, positive: bool = True
    ) -> float:
        given = kind.default(key)
        default = float(given) if isinstance(given, int | float) else 0.0  # no default: the caller asks
        if key not in raw:
            return default
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.err(
                (*p, key),
                f"'{key}' must be a number of seconds, got {type_name(v)} {v!r}{yaml_number_hint(v)}",
            )
            return default
        if (positive and v <= 0) or v < 0 or v > MAX_TIMEOUT_S:
            self.err(
                (*p, key),
                f"'{key}' must be {'> 0' if positive else '>= 0'} and at most "
                f"{MAX_TIMEOUT_S:g} seconds, got {v}",
            )
            return default
        return float(v)

    def identifier(self, raw: dict[str, Any], key: str, p: PathKey) -> str | None:
        if key not in raw:
            return None
        v = raw[key]
        if not isinstance(v, str) or not NAME_RE.match(v):
            self.err((*p, key), f"'{key}' must be a variable name, got {v!r}")
            return None
        return v

    def sublist(self, raw: dict[str, Any], key: str, p: PathKey, kind: StepKind) -> list[Step]:
        if key not in raw:
            if kind.option(key).required:
                self.err(p, f"{kind.name} step is missing required field '{key}'")
            return []
        return self.steps(raw[key], (*p, key))

    # -- one parser per step kind
    def p_say(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        t = self.template(raw["say"], (*p, "say"), "say text")
        return SayStep(loc=loc, text=t) if t is not None else None

    def p_ask(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        t = self.template(raw["ask"], (*p, "ask"), "ask text")
        timeout = self.number(raw, "timeout", p, _kind("ask"))
        on_timeout = self.sublist(raw, "on_timeout", p, _kind("ask"))
        return AskStep(loc=loc, text=t, timeout=timeout, on_timeout=on_timeout) if t is not None else None

    def p_wait(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        v = raw["wait"]
        if isinstance(v, str):
            t = self.template(v, (*p, "wait"), "wait")
            return WaitStep(loc=loc, seconds=t) if t is not None else None
        return WaitStep(loc=loc, seconds=v)  # type checked against the wait action's schema

    def p_wait_for(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        v = raw["wait_for"]
        if isinstance(v, str):
            events: tuple[str, ...] = (v,)
        elif isinstance(v, list) and v and all(isinstance(e, str) for e in v):
            events = tuple(v)
        else:
            self.err(
                (*p, "wait_for"), f"wait_for needs an event name or a list of event names, got {type_name(v)}"
            )
            return None
        where = self.expression(raw["where"], (*p, "where"), "condition") if "where" in raw else None
        return WaitForStep(
            loc=loc,
            events=events,
            timeout=self.number(raw, "timeout", p, _kind("wait_for")),
            where=where,
            store=self.identifier(raw, "store", p),
            on_timeout=self.sublist(raw, "on_timeout", p, _kind("wait_for")),
        )

    def p_decide(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        v = raw["decide"]
        if v is not None and v != {}:
            self.err(
                (*p, "decide"),
                f"write '- decide:' (options go beside it: candidates, store), got {type_name(v)}",
            )
        cands: tuple[str, ...] = ()
        if "candidates" in raw:
            c = raw["candidates"]
            if isinstance(c, list) and c and all(isinstance(x, str) for x in c):
                cands = tuple(c)
            else:
                self.err(
                    (*p, "candidates"),
                    f"'candidates' must be a non-empty list of adaptive action names, got {type_name(c)}",
                )
        return DecideStep(loc=loc, candidates=cands, store=self.identifier(raw, "store", p))

    def p_do(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        action = raw["do"]
        if not isinstance(action, str) or not action:
            self.err((*p, "do"), f"'do' must be an action name, got {type_name(action)}")
            return None
        params = raw.get("params", {})
        if params is None:
            params = {}
        if not isinstance(params, dict):
            self.err((*p, "params"), f"'params' must be a mapping, got {type_name(params)}")
            return None
        timeout = self.number(raw, "timeout", p, _kind("do")) if "timeout" in raw else None
        return DoStep(loc=loc, action=action, params=self.value(params, (*p, "params")), timeout=timeout)

    def p_set(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        v = raw["set"]
        if not isinstance(v, dict) or not v:
            self.err((*p, "set"), f"'set' must be a mapping of variable: value, got {type_name(v)}")
            return None
        out: dict[str, Any] = {}
        for k, val in v.items():
            if not isinstance(k, str) or not NAME_RE.match(k):
                self.err((*p, "set", k), f"invalid variable name {k!r}", key=True)
                continue
            out[k] = self.value(val, (*p, "set", k))
        return SetStep(loc=loc, assignments=out)

    def p_if(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        cond = self.expression(raw["if"], (*p, "if"), "condition")
        then = self.sublist(raw, "then", p, _kind("if"))
        other = self.sublist(raw, "else", p, _kind("if"))
        return IfStep(loc=loc, condition=cond, then=then, otherwise=other) if cond is not None else None

    def _loop_var(self, raw: dict[str, Any], p: PathKey, kind: StepKind) -> str:
        return self.identifier(raw, "as", p) or str(kind.default("as"))

    def p_loop(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        v = raw["loop"]
        over: Expression | list[Any] | None
        if isinstance(v, list):
            over = self.value(v, (*p, "loop"))
        else:
            over = self.expression(v, (*p, "loop"), "loop list")
        steps = self.sublist(raw, "steps", p, _kind("loop"))
        if over is None:
            return None
        return LoopStep(loc=loc, over=over, var=self._loop_var(raw, p, _kind("loop")), steps=steps)

    def p_repeat(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        v = raw["repeat"]
        times: Expression | int | None
        if isinstance(v, int) and not isinstance(v, bool):
            if not 0 <= v <= MAX_REPEAT:
                self.err((*p, "repeat"), f"'repeat' must be between 0 and {MAX_REPEAT}")
            times = v
        else:
            times = self.expression(v, (*p, "repeat"), "repeat count")
        steps = self.sublist(raw, "steps", p, _kind("repeat"))
        if times is None:
            return None
        return LoopStep(loc=loc, times=times, var=self._loop_var(raw, p, _kind("repeat")), steps=steps)

    def p_while(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        cond = self.expression(raw["while"], (*p, "while"), "condition")
        default_mx = _kind("while").default("max_iterations")
        mx = raw.get("max_iterations", default_mx)
        if isinstance(mx, bool) or not isinstance(mx, int) or mx < 1:
            self.err((*p, "max_iterations"), f"'max_iterations' must be a positive integer, got {mx!r}")
            mx = default_mx
        steps = self.sublist(raw, "steps", p, _kind("while"))
        if cond is None:
            return None
        return LoopStep(loc=loc, while_=cond, max_iterations=mx, steps=steps)

    def p_run(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        name = raw["run"]
        if not isinstance(name, str) or not name:
            self.err((*p, "run"), f"'run' must be a sub-activity name, got {type_name(name)}")
            return None
        args = raw.get("with", {}) or {}
        if not isinstance(args, dict):
            self.err((*p, "with"), f"'with' must be a mapping of parameter: value, got {type_name(args)}")
            args = {}
        return RunStep(loc=loc, activity=name, args=self.value(args, (*p, "with")))

    def p_log(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        default_level = _kind("log").default("level")
        level = raw.get("level", default_level)
        if level not in LOG_LEVELS:
            self.err((*p, "level"), f"log level must be one of {', '.join(LOG_LEVELS)}, got {level!r}")
            level = default_level
        t = self.template(raw["log"], (*p, "log"), "log message")
        return LogStep(loc=loc, message=t, level=str(level)) if t is not None else None

    def p_include(self, raw: dict[str, Any], p: PathKey, loc: Location) -> Step | None:
        rel = raw["include"]
        vp: PathKey = (*p, "include")
        if not isinstance(rel, str) or not rel.strip():
            self.err(vp, f"'include' must be a file path, got {type_name(rel)}")
            return None
        target = Path(self.file).parent / rel
        display = str(target)
        step = IncludeStep(loc=loc, target=rel, resolved=str(target.resolve()))
        if not target.is_file():
            what = "not a regular file" if target.exists() else "no such file"
            self.err(vp, f"cannot include '{rel}': {what} ({display})")
            return step
        if target.suffix.lower() not in SCRIPT_SUFFIXES:  # never read (and echo) a file that is no script
            self.err(
                vp, f"cannot include '{rel}': an activity script is a {' or '.join(SCRIPT_SUFFIXES)} file"
            )
            return step
        if step.resolved in self.stack:
            chain = [Path(s).name for s in self.stack[self.stack.index(step.resolved) :]]
            self.err(vp, f"include cycle: {' -> '.join([*chain, Path(step.resolved).name])}")
            return step
        if len(self.stack) >= MAX_INCLUDE_DEPTH:
            self.err(vp, f"includes nested deeper than {MAX_INCLUDE_DEPTH} files")
            return step
        n_before = len(self.loader.problems)
        step.script = self.loader.load(display, self.stack)
        if step.script is None and len(self.loader.problems) == n_before:  # pragma: no cover
            self.err(vp, f"cannot include '{rel}'")
        return step


_STEP_PARSERS: dict[str, Callable[[_FileParser, dict[str, Any], PathKey, Location], Step | None]] = {
    "say": _FileParser.p_say,
    "ask": _FileParser.p_ask,
    "wait": _FileParser.p_wait,
    "wait_for": _FileParser.p_wait_for,
    "decide": _FileParser.p_decide,
    "do": _FileParser.p_do,
    "set": _FileParser.p_set,
    "if": _FileParser.p_if,
    "loop": _FileParser.p_loop,
    "repeat": _FileParser.p_repeat,
    "while": _FileParser.p_while,
    "run": _FileParser.p_run,
    "include": _FileParser.p_include,
    "log": _FileParser.p_log,
}


def _included_scripts(script: ActivityScript, seen: dict[str, ActivityScript]) -> None:
    """Every script reachable through include steps, depth first, in file order."""
    for step in script.walk():
        if isinstance(step, IncludeStep) and step.script is not None and step.resolved not in seen:
            seen[step.resolved] = step.script
            _included_scripts(step.script, seen)


def _merge(root: ActivityScript, problems: list[Problem]) -> None:
    """Merge the included files' activities, handlers and variable defaults into ``root``."""
    includes: dict[str, ActivityScript] = {}
    _included_scripts(root, includes)
    root.includes = includes
    handler_seen: dict[str, Location] = {}
    merged_handlers: list[Handler] = []
    activities = dict(root.activities)
    for script in [root, *includes.values()]:
        for h in script.handlers:
            if h.name in handler_seen:
                problems.append(
                    Problem(
                        h.loc.file,
                        h.loc.line,
                        h.loc.col,
                        f"duplicate handler name '{h.name}' (first defined at {handler_seen[h.name]})",
                    )
                )
                continue
            handler_seen[h.name] = h.loc
            merged_handlers.append(h)
        if script is root:
            continue
        for name, act in script.activities.items():
            if name in activities and activities[name] is not act:
                problems.append(
                    Problem(
                        act.loc.file,
                        act.loc.line,
                        act.loc.col,
                        f"duplicate sub-activity '{name}' (first defined at {activities[name].loc})",
                    )
                )
                continue
            activities[name] = act
        for k, v in script.variables.items():
            root.variables.setdefault(k, v)
    root.handlers = merged_handlers
    root.activities = activities


def parse_script(path: str | Path) -> tuple[ActivityScript | None, list[Problem]]:
    """Load and structurally check a script and its includes; returns it with all problems.

    The script is None only if the file itself could not be read as a YAML mapping.
    """
    loader = _Loader()
    script = loader.load(str(path), ())
    if script is not None:
        _merge(script, loader.problems)
    return script, sorted(set(loader.problems))

"""The parsed activity-script model.

An :class:`ActivityScript` is what :func:`framework.dsl.loader.load_script` returns: plain
dataclasses, no robot needed (py_trees style: load, validate and render a script without
hardware). Every step, handler and sub-activity keeps the :class:`Location` it was written at,
so run-time errors and the planner's ``StepStarted`` events point back into the file.

Step kinds (see ``docs/dsl.md`` for the YAML syntax): :class:`SayStep`, :class:`AskStep`,
:class:`WaitStep`, :class:`WaitForStep`, :class:`DecideStep`, :class:`DoStep`,
:class:`SetStep`, :class:`IfStep`, :class:`LoopStep`, :class:`RunStep`,
:class:`IncludeStep`, :class:`LogStep`. :meth:`ActivityScript.describe` renders the whole
script as a readable tree.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from framework.core.events import Event, event_types
from framework.core.registry import did_you_mean
from framework.core.yaml_source import LoadedYaml, PathKey
from framework.dsl.conditions import Expression
from framework.dsl.grammar import (
    DEFAULT_ASK_TIMEOUT_S,
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_WAIT_FOR_TIMEOUT_S,
    FORMAT_VERSION,
)
from framework.dsl.templates import Template


@dataclass(frozen=True)
class Location:
    """Where something was written: file and 1-based line and column."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


#: A value in ``set`` or ``params``: literal data, a template, or a computed expression.
Value = Any


@dataclass
class Step:
    """Base of all steps; ``label`` is the optional ``name:`` written on the step."""

    loc: Location
    label: str | None = None
    #: The step's path in its YAML document, e.g. ``("steps", 3)`` (for precise error positions).
    path: PathKey = ()

    kind = "step"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        """Templates and expressions of this step with their YAML path relative to the step."""
        return []

    def children(self) -> list[tuple[str, list[Step]]]:
        """Nested step lists, with a heading each (for describe and for walking)."""
        return []

    def summary(self) -> str:
        return self.kind


@dataclass
class SayStep(Step):
    text: Template = field(default_factory=lambda: Template("", ()))
    kind = "say"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return [(("say",), self.text)]

    def summary(self) -> str:
        return f"say {_quote(self.text.source)}"


@dataclass
class AskStep(Step):
    text: Template = field(default_factory=lambda: Template("", ()))
    timeout: float = DEFAULT_ASK_TIMEOUT_S
    on_timeout: list[Step] = field(default_factory=list)
    kind = "ask"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return [(("ask",), self.text)]

    def children(self) -> list[tuple[str, list[Step]]]:
        return [("on_timeout", self.on_timeout)] if self.on_timeout else []

    def summary(self) -> str:
        return f"ask {_quote(self.text.source)} (round; timeout {self.timeout:g} s)"


@dataclass
class WaitStep(Step):
    seconds: Value = 0.0
    kind = "wait"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return [(("wait",), self.seconds)] if isinstance(self.seconds, Template | Expression) else []

    def summary(self) -> str:
        return f"wait {self.seconds} s"


@dataclass
class WaitForStep(Step):
    events: tuple[str, ...] = ()
    timeout: float = DEFAULT_WAIT_FOR_TIMEOUT_S
    where: Expression | None = None
    store: str | None = None
    on_timeout: list[Step] = field(default_factory=list)
    kind = "wait_for"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return [(("where",), self.where)] if self.where is not None else []

    def children(self) -> list[tuple[str, list[Step]]]:
        return [("on_timeout", self.on_timeout)] if self.on_timeout else []

    def summary(self) -> str:
        s = f"wait_for {' | '.join(self.events)} (timeout {self.timeout:g} s)"
        if self.where is not None:
            s += f" where {self.where}"
        return s + (f" -> {self.store}" if self.store else "")


@dataclass
class DecideStep(Step):
    candidates: tuple[str, ...] = ()  # empty: all adaptive actions
    store: str | None = None
    kind = "decide"

    def summary(self) -> str:
        c = ", ".join(self.candidates) if self.candidates else "all adaptive actions"
        return f"decide among {c}" + (f" -> {self.store}" if self.store else "")


@dataclass
class DoStep(Step):
    action: str = ""
    params: dict[str, Value] = field(default_factory=dict)
    #: Seconds of clock time the action may take (None: the action's own timeout).
    timeout: float | None = None
    kind = "do"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return nested_expressions(self.params, ("params",))

    def summary(self) -> str:
        ps = ", ".join(f"{k}={_short(v)}" for k, v in self.params.items())
        return f"do {self.action}({ps})"


@dataclass
class SetStep(Step):
    assignments: dict[str, Value] = field(default_factory=dict)
    kind = "set"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return nested_expressions(self.assignments, ("set",))

    def summary(self) -> str:
        return "set " + ", ".join(f"{k} = {_short(v)}" for k, v in self.assignments.items())


@dataclass
class IfStep(Step):
    condition: Expression | None = None
    then: list[Step] = field(default_factory=list)
    otherwise: list[Step] = field(default_factory=list)
    kind = "if"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return [(("if",), self.condition)] if self.condition is not None else []

    def children(self) -> list[tuple[str, list[Step]]]:
        out = [("then", self.then)]
        if self.otherwise:
            out.append(("else", self.otherwise))
        return out

    def summary(self) -> str:
        return f"if {self.condition}"


@dataclass
class LoopStep(Step):
    over: Expression | list[Any] | None = None
    times: Expression | int | None = None
    while_: Expression | None = None
    var: str = "item"
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    steps: list[Step] = field(default_factory=list)
    kind = "loop"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        out: list[tuple[PathKey, Template | Expression]] = []
        if isinstance(self.over, Expression):
            out.append((("loop",), self.over))
        elif self.over is not None:
            out += nested_expressions(self.over, ("loop",))
        if isinstance(self.times, Expression):
            out.append((("repeat",), self.times))
        if self.while_ is not None:
            out.append((("while",), self.while_))
        return out

    def children(self) -> list[tuple[str, list[Step]]]:
        return [("steps", self.steps)]

    def summary(self) -> str:
        if self.over is not None:
            what = f"over {self.over if isinstance(self.over, Expression) else _short(self.over)}"
            return f"loop {what} as {self.var}"
        if self.times is not None:
            return f"loop {self.times} times as {self.var}"
        return f"loop while {self.while_} (at most {self.max_iterations})"


@dataclass
class RunStep(Step):
    activity: str = ""
    args: dict[str, Value] = field(default_factory=dict)
    kind = "run"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return nested_expressions(self.args, ("with",))

    def summary(self) -> str:
        a = ", ".join(f"{k}={_short(v)}" for k, v in self.args.items())
        return f"run {self.activity}" + (f"({a})" if a else "")


@dataclass
class IncludeStep(Step):
    target: str = ""  # the file as written
    resolved: str = ""  # absolute path of the included file
    script: ActivityScript | None = None
    kind = "include"

    def children(self) -> list[tuple[str, list[Step]]]:
        return [(f"steps of {self.target}", self.script.steps)] if self.script else []

    def summary(self) -> str:
        return f"include {self.target}"


@dataclass
class LogStep(Step):
    message: Template = field(default_factory=lambda: Template("", ()))
    level: str = "info"
    kind = "log"

    def expressions(self) -> list[tuple[PathKey, Template | Expression]]:
        return [(("log",), self.message)]

    def summary(self) -> str:
        return f"log {self.level} {_quote(self.message.source)}"


@dataclass
class Handler:
    """Steps that run when an event arrives (see the planner for the exact semantics)."""

    name: str
    events: tuple[str, ...]
    loc: Location
    path: PathKey = ()
    steps: list[Step] = field(default_factory=list)
    mode: str = "interrupt"  # interrupt | parallel
    when: Expression | None = None
    once: bool = False

    def summary(self) -> str:
        s = f"{self.name}: on {' | '.join(self.events)} ({self.mode}"
        s += ", once)" if self.once else ")"
        return s + (f" when {self.when}" if self.when is not None else "")


@dataclass
class SubActivity:
    """A named, reusable list of steps with optional parameters (name -> default or None)."""

    name: str
    loc: Location
    path: PathKey = ()
    params: dict[str, Any] = field(default_factory=dict)
    required: tuple[str, ...] = ()
    steps: list[Step] = field(default_factory=list)


@dataclass
class ActivityScript:
    """A loaded activity script (with its includes resolved)."""

    file: str
    name: str
    version: str = FORMAT_VERSION
    description: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)
    variables: dict[str, Any] = field(default_factory=dict)
    steps: list[Step] = field(default_factory=list)
    handlers: list[Handler] = field(default_factory=list)
    activities: dict[str, SubActivity] = field(default_factory=dict)
    #: Every included script by resolved path (transitively), each loaded once.
    includes: dict[str, ActivityScript] = field(default_factory=dict)
    loc: Location | None = None
    #: The loaded YAML (positions of every node) and the file's lines, for error positions.
    source: LoadedYaml | None = field(default=None, repr=False, compare=False)
    lines: list[str] = field(default_factory=list, repr=False, compare=False)

    def walk(self) -> Iterator[Step]:
        """Every step of the main flow, handlers and sub-activities (depth first)."""
        roots: list[Step] = list(self.steps)
        for h in self.handlers:
            roots += h.steps
        for a in self.activities.values():
            roots += a.steps
        yield from walk_steps(roots)

    def unknown_variable(self, name: str) -> str | None:
        """Why ``name`` cannot be given a value from outside the script (None if it can): only
        the variables the script declares (its own and its includes') can be set."""
        if name in self.variables:
            return None
        declared = ", ".join(self.variables) or "none"
        return (
            f"unknown script variable {name!r}{did_you_mean(name, self.variables)} "
            f"({Path(self.file).name} declares: {declared})"
        )

    def describe(self) -> str:
        """A readable tree of the script (``hri validate --tree``)."""
        lines = [f"{self.name} (format version {self.version}) - {self.file}"]
        if self.description:
            lines.append(f"  {self.description.strip().splitlines()[0]}")
        sections: list[tuple[str, list[tuple[str, list[Any]]]]] = []
        if self.variables:
            sections.append(("variables", [(f"{k} = {_short(v)}", []) for k, v in self.variables.items()]))
        if self.handlers:
            sections.append(("handlers", [(h.summary(), h.steps) for h in self.handlers]))
        if self.activities:
            sections.append(
                (
                    "activities",
                    [
                        (f"{a.name}({', '.join(a.params)})" if a.params else a.name, a.steps)
                        for a in self.activities.values()
                    ],
                )
            )
        sections.append(("steps", [(_title(s), _kids(s)) for s in self.steps]))
        for i, (title, items) in enumerate(sections):
            last = i == len(sections) - 1
            lines.append(("└── " if last else "├── ") + title)
            _render(items, "    " if last else "│   ", lines)
        return "\n".join(lines)


def nested_expressions(value: Any, prefix: PathKey) -> list[tuple[PathKey, Template | Expression]]:
    """Templates and ``{expr: ...}`` expressions inside plain data, with their paths."""
    if isinstance(value, Template):
        return [(prefix, value)]
    if isinstance(value, Expression):
        return [((*prefix, "expr"), value)]
    out: list[tuple[PathKey, Template | Expression]] = []
    if isinstance(value, dict):
        for k, v in value.items():
            out += nested_expressions(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += nested_expressions(v, (*prefix, i))
    return out


def walk_steps(steps: list[Step]) -> Iterator[Step]:
    for s in steps:
        yield s
        for _, kids in s.children():
            if not isinstance(s, IncludeStep):
                yield from walk_steps(kids)


def _kids(step: Step) -> list[Any]:
    """Children of a step for rendering: headings with their step lists."""
    out: list[Any] = []
    for title, steps in step.children():
        if title in ("then", "steps") and len(step.children()) == 1:
            out += [(_title(s), _kids(s)) for s in steps]
        else:
            out.append((title, [(_title(s), _kids(s)) for s in steps]))
    return out


def _render(items: list[Any], prefix: str, lines: list[str]) -> None:
    for i, item in enumerate(items):
        last = i == len(items) - 1
        if isinstance(item, Step):
            text, kids = _title(item), _kids(item)
        else:
            text, kids = item
            kids = [k if isinstance(k, tuple) else (_title(k), _kids(k)) for k in kids]
        lines.append(prefix + ("└── " if last else "├── ") + text)
        _render(kids, prefix + ("    " if last else "│   "), lines)


def _title(step: Step) -> str:
    """A step in the tree: its ``name:`` label (if it has one) and its summary."""
    return f"{step.label}: {step.summary()}" if step.label else step.summary()


def _quote(s: str, n: int = 60) -> str:
    s = " ".join(s.split())
    return '"' + (s if len(s) <= n else s[: n - 1] + "…") + '"'


def _short(v: Any) -> str:
    if isinstance(v, Template):
        return _quote(v.source, 40)
    if isinstance(v, Expression):
        return f"({v})"
    if isinstance(v, list):
        return f"[{len(v)} items]" if len(v) > 3 else "[" + ", ".join(_short(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_short(x)}" for k, x in list(v.items())[:4]) + "}"
    if isinstance(v, str):
        return _quote(v, 40)
    if isinstance(v, bool) or v is None:  # as the script writes them (YAML)
        return "null" if v is None else "true" if v else "false"
    return repr(v)


def _snake(name: str) -> str:
    out = []
    for i, c in enumerate(name):
        if c.isupper() and i and (not name[i - 1].isupper() or (i + 1 < len(name) and name[i + 1].islower())):
            out.append("_")
        out.append(c.lower())
    return "".join(out)


def dsl_event_types() -> dict[str, type[Event]]:
    """The event names scripts use (``on:``, ``wait_for:``) -> event types.

    Each registered event type is available under its class name in snake case
    (``QuestionDetected`` -> ``question_detected``; a trailing ``Event`` is dropped:
    ``ErrorEvent`` -> ``error``), so a new event type is usable in scripts as soon as it is
    registered.
    """
    out: dict[str, type[Event]] = {}
    for name, cls in sorted(event_types().items()):
        base = name[:-5] if name.endswith("Event") and name != "Event" else name
        out[_snake(base)] = cls
    return out


#: Variables every script can read (besides its own): see docs/dsl.md "Variables".
BUILTIN_VARIABLES: dict[str, str] = {
    "round": "number of rounds completed in this talk (= the number of the next round)",
    "talk": "the talk number (0 for the first talk with a person)",
    "person": "the person's id, '' if unknown",
    "robot": "the robot's expressive state (volume, speech_rate, pitch, gesture_style, movements, "
    "gaze, gaze_strategy)",
    "perception": "live perception of the current (or last) round: emotion.<e>, gaze.<g>, questions, "
    "user_speech_time, silence_detected, face_lost, face_present, user_speaking, "
    "last_emotion, last_gaze",
    "last_round": "the last completed round: round, prompt, answer, timed_out, duration, observation",
    "decision": "the adaptive action chosen by the last decide step ('' before the first)",
}
#: Keys under ``perception`` (the validator checks ``perception.<key>`` paths against these).
PERCEPTION_KEYS: tuple[str, ...] = (
    "emotion",
    "gaze",
    "questions",
    "user_speech_time",
    "silence_detected",
    "face_lost",
    "face_present",
    "user_speaking",
    "last_emotion",
    "last_gaze",
    "time_from_last_event",
    "time_from_last_question",
)
#: Keys under ``last_round``.
LAST_ROUND_KEYS: tuple[str, ...] = ("round", "prompt", "answer", "timed_out", "duration", "observation")
#: Keys under ``loop`` inside a loop body.
LOOP_KEYS: tuple[str, ...] = ("index", "index0", "length", "first", "last")

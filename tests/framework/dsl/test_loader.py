"""Loading activity scripts: the model, includes, describe(), templates, conditions, ``hri schema``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from framework.core.errors import ValidationError
from framework.dsl.conditions import Expression, ExpressionError
from framework.dsl.loader import load_script
from framework.dsl.script import AskStep, DecideStep, IncludeStep, LoopStep, RunStep, SayStep
from framework.dsl.templates import Template, TemplateError
from tests.support.cli_helpers import hri as main
from tests.support.paths import ACTIVITY_SCRIPTS

SCRIPTS = ACTIVITY_SCRIPTS


def test_job_interview_structure() -> None:
    s = load_script(SCRIPTS / "job_interview.yaml")
    assert s.name == "job_interview" and s.version == "1"
    assert len(s.variables["questions"]) == 12
    kinds = [st.kind for st in s.steps]
    assert kinds[:2] == ["say", "ask"] and kinds[-2:] == ["say", "do"]
    loop = next(st for st in s.steps if isinstance(st, LoopStep))
    assert [type(x) for x in loop.steps] == [DecideStep, AskStep]
    assert loop.var == "question" and str(loop.over) == "questions"
    ask = loop.steps[1]
    assert isinstance(ask, AskStep) and ask.timeout == 90 and ask.loc.line > 1
    assert ask.loc.file.endswith("job_interview.yaml")
    [h] = s.handlers
    assert h.events == ("question_detected",) and h.mode == "interrupt"


def test_describe_renders_tree_without_robot() -> None:
    text = load_script(SCRIPTS / "museum_guide.yaml").describe()
    assert text.splitlines()[0].startswith("museum_guide (format version 1)")
    for piece in (
        "├── handlers",
        "visitor_question: on question_detected (interrupt)",
        "visitor_looks_away: on gaze_sample (parallel)",
        "loop over exhibits as exhibit",
        "run present_exhibit",
        "include common/farewell.yaml",
        "steps of common/farewell.yaml",
        "run wave_goodbye",
        "if perception.emotion.happy > 0.3",
    ):
        assert piece in text, piece


def test_include_merges_activities_and_variable_defaults() -> None:
    s = load_script(SCRIPTS / "museum_guide.yaml")
    inc = next(st for st in s.steps if isinstance(st, IncludeStep))
    assert inc.script is not None and inc.script.name == "farewell"
    assert "wave_goodbye" in s.activities and "present_exhibit" in s.activities
    assert s.variables["visitor"] == "visitor"  # the including script's value wins over the default
    assert s.activities["wave_goodbye"].params == {"line": "Goodbye!"}
    assert list(s.includes) == [inc.resolved]
    run = next(st for st in inc.script.steps if isinstance(st, RunStep))
    assert run.activity == "wave_goodbye"


def test_duplicate_activity_across_includes(tmp_path: Path) -> None:
    (tmp_path / "lib.yaml").write_text(
        'version: "1"\nname: lib\nactivities:\n  greet:\n    - say: hi\nsteps: []\n'
    )
    (tmp_path / "main.yaml").write_text(
        'version: "1"\nname: main\nactivities:\n  greet:\n    - say: hello\n'
        "steps:\n  - include: lib.yaml\n  - run: greet\n"
    )
    with pytest.raises(ValidationError) as info:
        load_script(tmp_path / "main.yaml")
    [p] = info.value.problems
    assert (Path(p.file).name, p.line, p.col) == ("lib.yaml", 4, 3)
    assert p.message == f"duplicate sub-activity 'greet' (first defined at {tmp_path / 'main.yaml'}:4:3)"


def test_same_file_included_twice_is_loaded_once(tmp_path: Path) -> None:
    (tmp_path / "part.yaml").write_text('version: "1"\nname: part\nsteps:\n  - say: part\n')
    (tmp_path / "main.yaml").write_text(
        'version: "1"\nname: main\nsteps:\n  - include: part.yaml\n  - include: ./part.yaml\n'
    )
    s = load_script(tmp_path / "main.yaml")
    a, b = s.steps
    assert isinstance(a, IncludeStep) and isinstance(b, IncludeStep) and a.script is b.script


def test_bare_decide_and_shorthands(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(
        'version: 1\nname: s\nsteps:\n  - decide\n  - say: 42\n  - wait: "{pause}"\nvariables:\n  pause: 2\n'
    )
    s = load_script(f)
    assert isinstance(s.steps[0], DecideStep) and isinstance(s.steps[1], SayStep)
    assert s.steps[1].text.source == "42"


@pytest.mark.parametrize(
    "source,env,value",
    [
        (
            "perception.emotion.happy > 0.3 and round < 6",
            {"perception": {"emotion": {"happy": 0.5}}, "round": 2},
            True,
        ),
        ("0 < x <= 1", {"x": 1}, True),
        ("name in ['a', 'b'] or not flag", {"name": "c", "flag": True}, False),
        ("len(items) * 2 + items[1] % 3", {"items": [5, 7]}, 5),
        ("contains(lower(text), 'hint')", {"text": "A HINT please"}, True),
        ("d['k'] == null", {"d": {"k": None}}, True),
        ("true and max(1, 2) == 2", {}, True),
    ],
)
def test_conditions_evaluate(source: str, env: dict[str, Any], value: Any) -> None:
    assert Expression.parse(source).evaluate(env) == value


@pytest.mark.parametrize(
    "source,message",
    [
        ("__import__('os').system('x')", "only plain function calls are allowed"),
        ("__import__('os')", "unknown function '__import__'"),
        ("open('/etc/passwd')", "unknown function 'open'"),
        ("x.__class__", None),
        ("2 ** 100000", "operator '**' is not allowed"),
        ("(lambda: 1)()", "only plain function calls are allowed"),
        ("lambda: 1", "Lambda is not allowed in an expression"),
        ("[x for x in y]", "ListComp is not allowed in an expression"),
        ("a if b else c", "'x if c else y' is not allowed; use an if step"),
        ("x is None", "'is' comparisons are not allowed; use == or !="),
        ("a[1:2]", "slices are not allowed"),
        ("round >", "syntax error"),
    ],
)
def test_conditions_reject_unsafe_code(source: str, message: str | None) -> None:
    if message is None:  # parses, but cannot reach Python attributes at run time
        with pytest.raises(ExpressionError, match="has no key '__class__'"):
            Expression.parse(source).evaluate({"x": {}})
        with pytest.raises(ExpressionError, match="cannot look up"):
            Expression.parse(source).evaluate({"x": "text"})
        return
    with pytest.raises(ExpressionError, match=message.replace("(", r"\(").replace("*", r"\*")):
        Expression.parse(source)


def test_string_repetition_is_refused() -> None:
    with pytest.raises(ExpressionError, match="operator '\\*' needs numbers"):
        Expression.parse("s * 1000000000").evaluate({"s": "a"})


def test_references_and_offsets() -> None:
    refs = Expression.parse("  a.b[0] > c and len(d)").references()
    assert [(r.dotted, r.offset) for r in refs] == [("a.b[0]", 2), ("c", 11), ("d", 21)]


def test_templates() -> None:
    t = Template.parse("Q{loop.index}: {question} {{literal}} {score * 10}")
    env = {"loop": {"index": 3}, "question": "Why?", "score": 0.5}
    assert t.render(env) == "Q3: Why? {literal} 5"
    assert Template.parse("{n}").value({"n": 4}) == 4  # single field keeps its type
    assert Template.parse("x {flag}").render({"flag": True}) == "x true"
    assert [r.dotted for r, _ in t.references()] == ["loop.index", "question", "score"]
    for bad, offset in (("a {b", 2), ("a } b", 2), ("{x.__class__()}", 1), ("{1 +}", 1)):
        with pytest.raises(TemplateError) as info:
            Template.parse(bad)
        assert info.value.offset >= offset


def test_cli_schema_prints_json_with_actions(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "say" in schema["$defs"]["action_name"]["enum"]
    assert "question_detected" in schema["$defs"]["event_name"]["enum"]
    plugin = tmp_path / "wave_plugin.py"
    plugin.write_text(
        "from actions import Action, register_action\n"
        "@register_action\n"
        "class WaveTest(Action):\n"
        "    name = 'wave_test_schema'\n"
        "    parameters = {'type': 'object', 'properties': {'arm': {'enum': ['left', 'right']}},\n"
        "                  'additionalProperties': False}\n"
        "    async def execute(self, ctx, params):\n"
        "        return None\n"
    )
    out = tmp_path / "schema.json"
    from framework.interaction.action import ACTIONS

    try:
        assert main(["schema", "--actions", str(plugin), "--out", str(out)]) == 0
        schema = json.loads(out.read_text())
        assert "wave_test_schema" in schema["$defs"]["action_name"]["enum"]
        assert schema["$defs"]["do_step"]["allOf"]
        script = tmp_path / "s.yaml"
        script.write_text('version: "1"\nname: s\nsteps:\n  - do: wave_test_schema\n    params: {arm: up}\n')
        assert main(["validate", str(script)]) == 1  # the plug-in is registered in this process now
        assert (
            capsys.readouterr()
            .out.strip()
            .endswith(
                "s.yaml:5:19: action 'wave_test_schema': parameter 'arm': "
                "'up' is not one of ['left', 'right']"
            )
        )
    finally:
        ACTIONS.unregister("wave_test_schema")


def test_describe_shows_step_names_loop_variables_and_yaml_values(tmp_path: Path) -> None:
    f = tmp_path / "tree.yaml"
    f.write_text(
        'version: "1"\nname: tree\nvariables:\n  flag: true\n  nothing: null\nsteps:\n'
        '  - name: greeting\n    say: "Hello"\n  - repeat: 3\n    as: k\n    steps:\n'
        '      - name: count\n        say: "{k}"\n  - set: {done: false, items: [true, 1.5]}\n'
        '  - while: "flag"\n    max_iterations: 2\n    steps: []\n'
    )
    lines = load_script(f).describe().splitlines()
    assert lines[1:] == [
        "├── variables",
        "│   ├── flag = true",
        "│   └── nothing = null",
        "└── steps",
        '    ├── greeting: say "Hello"',
        "    ├── loop 3 times as k",
        '    │   └── count: say "{k}"',
        "    ├── set done = false, items = [true, 1.5]",
        "    └── loop while flag (at most 2)",
    ]

"""The broken-script corpus: every problem is reported, with its exact line, column and message."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from framework.core.errors import ValidationError
from framework.dsl.loader import load_script, validate_file
from tests.support.cli_helpers import hri as main
from tests.support.paths import ACTIVITY_SCRIPTS, BROKEN_SCRIPTS

DATA = BROKEN_SCRIPTS
SCRIPTS = ACTIVITY_SCRIPTS

ADAPTIVE = (
    "nothing, louder, quieter, gesture_normal, gesture_calm, gesture_vivid, faster, slower, "
    "pitch_higher, pitch_lower, movements_on, movements_off, gaze_on, gaze_off"
)

EXPECTED: dict[str, list[str]] = {
    "yaml_syntax.yaml": [
        "yaml_syntax.yaml:5:11: YAML syntax error: expected <block end>, but found '<scalar>'"
    ],
    "unknown_action.yaml": [
        "unknown_action.yaml:5:9: unknown action 'wave_hand' (registered: {ACTIONS}; see 'hri actions')",
        f"unknown_action.yaml:8:26: unknown adaptive action 'lauder'; did you mean 'louder'? "
        f"(expected one of: {ADAPTIVE})",
    ],
    "wrong_param_type.yaml": [
        "wrong_param_type.yaml:6:16: action 'wait': parameter 'seconds': 'ten' is not of type 'number'",
        "wrong_param_type.yaml:8:24: action 'gaze_strategy': parameter 'strategy': 'sideways' is not one of "
        "['human', 'stare', 'random']",
        "wrong_param_type.yaml:9:11: action 'wait': parameter 'seconds': -1 is less than the minimum of 0",
        "wrong_param_type.yaml:11:26: action 'gesture': unknown parameter 'speed' (allowed: name)",
    ],
    "missing_field.yaml": [
        "missing_field.yaml:5:13: action 'gesture': missing required parameter 'name'",
        "missing_field.yaml:6:5: if step is missing required field 'then'",
        "missing_field.yaml:7:5: loop step is missing required field 'steps'",
    ],
    "missing_steps.yaml": ["missing_steps.yaml:1:1: missing required field 'steps'"],
    "unknown_event.yaml": [
        "unknown_event.yaml:5:9: unknown event 'question_asked'; did you mean 'question_detected'? "
        "(see 'Events' in docs/dsl.md)",
        "unknown_event.yaml:9:15: unknown event 'silence'; did you mean 'silence_detected'? "
        "(see 'Events' in docs/dsl.md)",
    ],
    "undefined_variable.yaml": [
        "undefined_variable.yaml:7:18: undefined variable 'nmae'; did you mean 'name'?",
        "undefined_variable.yaml:8:10: undefined variable 'scroe'; did you mean 'score'?",
        "undefined_variable.yaml:8:24: unknown emotion 'hapy' in perception.emotion; did you mean 'happy'? "
        "(one of: angry, disgust, fear, happy, sad, surprise, neutral)",
        "undefined_variable.yaml:10:16: 'event' is only available in handlers and in wait_for 'where' "
        "conditions",
        "undefined_variable.yaml:14:25: 'loop' has no key 'idx' (keys: index, index0, length, first, last)",
        "undefined_variable.yaml:15:12: undefined variable 'letter'",
    ],
    "duplicate_names.yaml": ["duplicate_names.yaml:15:3: duplicate key 'greet'"],
    "object_tag.yaml": [
        "object_tag.yaml:4:10: YAML tag 'tag:yaml.org,2002:python/object/apply:os.system' is not allowed: "
        "scripts are data, tags that construct objects are refused"
    ],
    "alias_bomb.yaml": [
        "alias_bomb.yaml:4:46: document expands to more than 200000 nodes (alias expansion); refusing to load"
    ],
    "deep_nesting.yaml": ["deep_nesting.yaml:4:68: document nested deeper than 64 levels"],
    "bad_include.yaml": [
        "bad_include.yaml:4:14: cannot include 'missing/file.yaml': no such file ({DATA}/missing/file.yaml)",
        "cycle_b.yaml:5:14: include cycle: cycle_a.yaml -> cycle_b.yaml -> cycle_a.yaml",
    ],
    "wrong_version.yaml": [
        "wrong_version.yaml:1:10: unsupported script format version '2' (this framework reads version 1)"
    ],
    "wrong_types.yaml": [
        "wrong_types.yaml:5:14: 'timeout' must be a number of seconds, got string 'ten'",
        "wrong_types.yaml:6:5: unknown key 'timout' in ask step (allowed: name, timeout, on_timeout); "
        "did you mean 'timeout'?",
        "wrong_types.yaml:7:5: unknown step kind 'sya' (expected one of: say, ask, wait, wait_for, "
        "decide, do, "
        "set, if, loop, repeat, while, run, include, log); did you mean 'say'?",
        "wrong_types.yaml:9:5: step has several kinds (say, ask): write one step per list item",
        "wrong_types.yaml:10:10: 'set' must be a mapping of variable: value, got list",
        "wrong_types.yaml:11:10: invalid condition 'round >': syntax error: invalid syntax",
        "wrong_types.yaml:14:12: expected a list of steps, got string",
        "wrong_types.yaml:15:17: unclosed '{' in template (write '{{' for a literal brace)",
    ],
    "recursion.yaml": [
        "recursion.yaml:7:12: sub-activity 'ping' calls itself (ping -> pong -> ping); recursion is not "
        "allowed",
        "recursion.yaml:17:9: 'ask' steps are not allowed in parallel handlers (rounds and decisions belong "
        "to the main flow; use mode: interrupt)",
        "recursion.yaml:20:5: run greet: missing argument 'who' (write with: {who: ...})",
        "recursion.yaml:22:24: sub-activity 'greet' has no parameter 'whom' (parameters: who)",
        "recursion.yaml:23:10: unknown sub-activity 'grete'; did you mean 'greet'? (defined: ping, "
        "pong, greet)",
        "recursion.yaml:24:11: cannot assign built-in variable 'round'",
    ],
}


def _shown(problems: list) -> list[str]:
    return [f"{Path(p.file).name}:{p.line}:{p.col}: {p.message}" for p in problems]


def _expected(name: str) -> list[str]:
    from framework.interaction.action import ACTIONS

    return [e.replace("{ACTIONS}", ", ".join(ACTIONS)).replace("{DATA}", str(DATA)) for e in EXPECTED[name]]


HOSTILE = ("alias_bomb.yaml", "deep_nesting.yaml")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_broken_script_reports_exact_positions(name: str) -> None:
    t = time.perf_counter()
    problems = validate_file(str(DATA / name))
    assert _shown(problems) == _expected(name)
    if name in HOSTILE:  # fails fast instead of exhausting memory
        assert time.perf_counter() - t < 60.0  # bounded (measured: well under a second)
        return
    with pytest.raises(ValidationError) as info:
        load_script(str(DATA / name))
    assert _shown(info.value.problems) == _expected(name)


def test_corpus_is_covered() -> None:
    files = {p.name for p in DATA.glob("*.yaml")} - {"cycle_a.yaml", "cycle_b.yaml"}
    assert files == set(EXPECTED)


def test_include_cycle_reported_for_each_root() -> None:
    assert _shown(validate_file(str(DATA / "cycle_a.yaml"))) == [
        "cycle_b.yaml:5:14: include cycle: cycle_a.yaml -> cycle_b.yaml -> cycle_a.yaml"
    ]


def test_shipped_scripts_are_valid() -> None:
    for path in sorted(SCRIPTS.glob("**/*.yaml")):
        assert validate_file(str(path)) == [], path


def test_event_field_checked_in_handlers(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(
        'version: "1"\nname: s\nhandlers:\n  - name: h\n    on: emotion_sample\n'
        '    when: "event.emotoin == \'happy\'"\n    steps:\n      - say: "{event.emotion}"\n'
        "steps:\n  - wait_for: gaze_sample\n    where: \"event.direction == 'down'\"\n"
    )
    assert _shown(validate_file(str(f))) == [
        "s.yaml:6:12: event emotion_sample has no field 'emotoin'; did you mean 'emotion'? "
        "(fields: confidence, emotion, source, time, topic, type)"
    ]


def test_cli_validate_reports_every_problem_and_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    good = str(SCRIPTS / "job_interview.yaml")
    bad = str(DATA / "wrong_types.yaml")
    rc = main(["validate", good, bad])
    out = capsys.readouterr()
    assert rc == 1
    lines = out.out.splitlines()
    assert lines[0] == f"{good}: ok"
    assert len(lines) == 1 + len(EXPECTED["wrong_types.yaml"])
    assert all(line.startswith(f"{bad}:") for line in lines[1:])
    assert "Traceback" not in out.out + out.err
    from framework.cli.main import main as real_main

    assert real_main(["validate", good]) == 0  # the real entry point, once


def test_cli_validate_missing_file_and_tree(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc = main(["validate", str(tmp_path / "nope.yaml")])
    out = capsys.readouterr().out
    assert rc == 1 and out.startswith(f"{tmp_path / 'nope.yaml'}:1:1: cannot read file")
    assert main(["validate", "--tree", str(SCRIPTS / "quiz.yaml")]) == 0
    out = capsys.readouterr().out
    assert "loop over quiz as item" in out and "decide among nothing, louder, quieter" in out


def test_reserved_variable_names_and_braced_expressions(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(
        'version: "1"\nname: s\nvariables:\n  round: 1\n  times: 2\n'
        'steps:\n  - repeat: "{tims}"\n    steps: []\n'
    )
    assert _shown(validate_file(str(f))) == [
        "s.yaml:4:3: variable name 'round' is reserved for a built-in",
        "s.yaml:7:15: undefined variable 'tims'; did you mean 'times'?",
    ]


def test_repeat_with_a_word_expects_a_number(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(
        'version: "1"\nname: s\nvariables:\n  times: 2\nsteps:\n'
        '  - repeat: "three"\n    steps: []\n  - repeat: times\n    steps: []\n'
        "  - repeat: tims\n    steps: []\n"
    )
    assert _shown(validate_file(str(f))) == [
        "s.yaml:6:13: 'repeat' expects a number (or an expression), got 'three', which names no variable",
        "s.yaml:10:13: 'repeat' expects a number (or an expression), got 'tims', which names no variable; "
        "did you mean 'times'?",
    ]

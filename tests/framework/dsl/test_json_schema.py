"""The JSON Schema ``hri schema`` generates from the loader's grammar, checked with a standard
validator (jsonschema, Draft 2020-12) on scripts read as an editor reads them (YAML 1.2).

Every script the loader accepts during the test suite is also checked against the schema (see
``tests/conftest.py``); here: the shipped scripts, the broken corpus and a set of structural
mistakes that both the loader and the schema must refuse.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from framework.dsl.grammar import STEP_KINDS, STEP_LABEL
from framework.dsl.json_schema import build_schema
from framework.dsl.loader import validate_file
from tests.support.paths import ACTIVITY_SCRIPTS, BROKEN_SCRIPTS, REPO_ROOT
from tests.support.schema_check import Yaml12Loader, load_yaml12, schema_errors

SHIPPED = sorted(ACTIVITY_SCRIPTS.glob("**/*.yaml"))
BROKEN = BROKEN_SCRIPTS


def test_schema_is_valid_draft_2020_12() -> None:
    schema = build_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert "question_detected" in schema["$defs"]["event_name"]["enum"]
    assert {"say", "gesture", "louder"} <= set(schema["$defs"]["action_name"]["enum"])


def test_yaml12_reading_keeps_on_as_a_string() -> None:
    assert yaml.load("on: x\nyes: no\nt: true", Loader=Yaml12Loader) == {"on": "x", "yes": "no", "t": True}
    assert yaml.safe_load("on: x") == {True: "x"}  # PyYAML (YAML 1.1): why the loader above exists


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(REPO_ROOT)))
def test_shipped_scripts_validate(path: Path) -> None:
    assert validate_file(path) == []
    assert schema_errors(load_yaml12(path)) == []


def test_every_step_kind_and_option_is_in_the_schema() -> None:
    defs = build_schema()["$defs"]
    for kind in STEP_KINDS:
        step = defs[f"{kind.name}_step"]
        assert list(step["properties"]) == list(kind.keys)
        assert step["required"] == [kind.name, *kind.required()]
        assert step["additionalProperties"] is False
        assert step["properties"][STEP_LABEL.name]["type"] == "string"
    assert defs["ask_step"]["properties"]["timeout"]["default"] == 60.0
    assert defs["handler"]["properties"]["mode"]["default"] == "interrupt"


#: Scripts of the broken corpus whose mistakes are structural: the schema refuses them too.
STRUCTURALLY_BROKEN = (
    "wrong_types.yaml",
    "missing_field.yaml",
    "missing_steps.yaml",
    "wrong_version.yaml",
    "unknown_event.yaml",
    "unknown_action.yaml",
    "wrong_param_type.yaml",
)


@pytest.mark.parametrize("name", STRUCTURALLY_BROKEN)
def test_structurally_broken_corpus_is_refused_by_the_schema(name: str) -> None:
    assert validate_file(BROKEN / name)
    assert schema_errors(load_yaml12(BROKEN / name))


HEAD = 'version: "1"\nname: s\n'
#: (what is wrong, the script: HEAD + what follows it)
NEGATIVE: list[tuple[str, str]] = [
    ("unknown step kind", "steps:\n  - sya: hi\n"),
    ("unknown option", "steps:\n  - ask: hi\n    timout: 5\n"),
    ("two kinds in one step", "steps:\n  - say: hi\n    ask: hi\n"),
    ("timeout not positive", "steps:\n  - ask: hi\n    timeout: 0\n"),
    ("repeat out of range", "steps:\n  - repeat: 100001\n    steps: []\n"),
    ("loop without steps", "steps:\n  - loop: [1, 2]\n"),
    ("bad store name", "steps:\n  - wait_for: face_found\n    store: 2x\n"),
    ("decide with a value", "steps:\n  - decide: louder\n"),
    ("unknown adaptive action", "steps:\n  - decide:\n    candidates: [lauder]\n"),
    ("bad log level", "steps:\n  - log: hi\n    level: loud\n"),
    ("empty set", "steps:\n  - set: {}\n"),
    ("unknown top-level key", "stpes: []\nsteps: []\n"),
    ("missing steps", "description: no steps\n"),
    ("handler without on", "handlers:\n  - name: h\n    steps: []\nsteps: []\n"),
    (
        "bad handler mode",
        "handlers:\n  - name: h\n    on: face_found\n    mode: later\n    steps: []\nsteps: []\n",
    ),
    ("unknown key in a sub-activity", "activities:\n  a:\n    stesp: []\n    steps: []\nsteps: []\n"),
    ("bad variable name", "variables:\n  2x: 1\nsteps: []\n"),
    ("missing version", "steps: []\n"),
]


@pytest.mark.parametrize("what,body", NEGATIVE, ids=[w for w, _ in NEGATIVE])
def test_loader_and_schema_refuse_the_same_structural_mistakes(what: str, body: str, tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(HEAD.replace('version: "1"\n', "") + body if what == "missing version" else HEAD + body)
    assert validate_file(f), what
    assert schema_errors(load_yaml12(f)), what


def test_do_params_follow_each_action_schema_and_allow_computed_values() -> None:
    def errors(params: Any) -> list[str]:
        return schema_errors({"version": "1", "name": "s", "steps": [{"do": "wait", "params": params}]})

    assert errors({"seconds": 2}) == []
    assert errors({"seconds": "{pause}"}) == []  # checked when the step runs
    assert errors({"seconds": {"expr": "pause * 2"}}) == []
    assert errors({"seconds": "ten"}) and errors({"secs": 2}) and errors({})
    assert schema_errors({"version": "1", "name": "s", "steps": [{"do": "gesture"}]})  # 'name' required
    assert schema_errors({"version": "1", "name": "s", "steps": [{"do": "louder", "params": None}]}) == []

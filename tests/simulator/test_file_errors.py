"""Persona and rule-file errors point at FILE:LINE:COL; failing rules surface as RuleError."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from framework.core.errors import ConfigError, RuleError, ValidationError
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation
from simulator.behaviour.persona import PERSONA_DIR, load_persona, load_persona_file
from simulator.expert_system.engine import RuleEngine
from simulator.expert_system.language import load_rules, parse_rules

GOOD = """rule positive_emotion priority 10:
    all(sample & pos_after >= 0.5)
    then emit positive_emotion
rule good priority 90: all(positive_emotion) then label good
rule default priority 99: all(sample) then label neutral
"""


def problems(exc: ValidationError) -> list[str]:
    return [str(p) for p in exc.problems]


@pytest.mark.parametrize(
    "text,line,col,fragment",
    [
        (
            "rule a priority 10:\n    all(sample & pos_after >= 0.5\n    then label good\n",
            3,
            5,
            "expected ')'",
        ),
        ("rule a priority ten:\n    all(sample) then label good\n", 1, 17, "integer priority"),
        ("rule a priority 10:\n    all(sample) then label great\n", 2, 28, "expected a label"),
        ("rule a priority 10:\n    all(sample) then shout x\n", 2, 22, "'emit' or 'label'"),
        ("rule a priority 10:\n    all(sample & pos_after >= 0.5 $)\n", 2, 35, "unexpected character"),
        (
            "rule a priority 10:\n  all(sample & volume == lound) then label bad\n",
            2,
            16,
            "volume cannot be 'lound'",
        ),
        (
            "rule a priority 10:\n  all(sample & happyness > 0.5) then label bad\n",
            2,
            16,
            "no field 'happyness'",
        ),
        ("rule a priority 10:\n  all(sample & volume > 2) then label bad\n", 2, 16, "category"),
        ("rule a priority 10:\n  all(sample & pos_after == high) then label bad\n", 2, 16, "is a number"),
        ("rule a priority 10:\n  all(engaged) then label bad\n", 2, 7, "nor emitted by any rule"),
        (
            "rule a priority 10: all(sample) then emit x\nrule b priority 10: all(x) then label bad\n",
            2,
            25,
            "earlier levels",
        ),
        (
            "rule a priority 10: all(sample) then label bad\n"
            "rule a priority 11: all(sample) then label good\n",
            2,
            1,
            "duplicate rule name",
        ),
        ("rule a priority 10: all(sample) then emit x\n", 1, 1, "no rule concludes a label"),
        ("rule a priority 10: all(none(sample)) then label bad\n", 1, 1, "at least one fact"),
    ],
)
def test_rule_file_errors_have_positions(text: str, line: int, col: int, fragment: str) -> None:
    with pytest.raises(ValidationError) as info:
        parse_rules(text, "bad.rules")
    msgs = problems(info.value)
    assert any(m.startswith(f"bad.rules:{line}:{col}: ") and fragment in m for m in msgs), msgs


def test_rule_file_error_from_disk(tmp_path: Path) -> None:
    p = tmp_path / "x.rules"
    p.write_text(GOOD.replace("pos_after", "pos_aftr"))
    with pytest.raises(ValidationError, match=re.escape(f"{p}:2:18: sample has no field 'pos_aftr'")):
        load_rules(p)


def test_shipped_rule_files_are_valid_and_large() -> None:
    from simulator.expert_system.engine import RULES_DIR

    for name, minimum in (("talkative", 70), ("reserved", 60), ("anxious", 60)):
        rf = load_rules(RULES_DIR / f"{name}.rules")
        assert len(rf.rules) >= minimum
        assert {r.target for r in rf.rules if r.conclusion == "label"} == {"good", "bad", "neutral"}


def _persona_text() -> str:
    return (PERSONA_DIR / "talkative.yaml").read_text()


@pytest.mark.parametrize(
    "old,new,fragment",
    [
        ("question_rate: 0.06", "question_rate: -1", "less than the minimum"),
        ("  sigma: 0.35", "  sigmaa: 0.35", "unknown key 'sigmaa'"),
        ("gesture: {level: vivid", "gesture: {level: sparkly", "is not one of"),
        ("happy: 0.30", "happy: 0.50", "must sum to 1"),
        ("pause_s: [0.3, 1.2]", "pause_s: [0.3, 2.5]", "shorter than speech.silence_s"),
        ("version: 1", "version: 2", "version"),
    ],
)
def test_persona_errors_have_positions(tmp_path: Path, old: str, new: str, fragment: str) -> None:
    text = _persona_text()
    assert old in text
    bad = text.replace(old, new, 1)
    line = next(i for i, ln in enumerate(bad.splitlines(), 1) if new.strip() in ln)
    p = tmp_path / "p.yaml"
    p.write_text(bad)
    with pytest.raises(ValidationError) as info:
        load_persona_file(p)
    msgs = problems(info.value)
    assert any(m.startswith(f"{p}:{line}:") and fragment in m for m in msgs), msgs


def test_persona_yaml_syntax_error(tmp_path: Path) -> None:
    p = tmp_path / "p.yaml"
    p.write_text("name: x\nspeech: {mean_s: 3\n")
    with pytest.raises(ValidationError, match=re.escape(str(p)) + r":\d+:\d+: YAML syntax error"):
        load_persona_file(p)


def test_unknown_persona() -> None:
    with pytest.raises(ConfigError, match="unknown persona 'chatty'.*talkative"):
        load_persona("chatty")


class _FailingEngine(RuleEngine):
    """An engine whose rule ``good`` raises inside its rule action."""

    def _fire(self, rule: Any) -> None:
        super()._fire(rule)
        if rule.name == "good":
            raise ZeroDivisionError("boom in rule")


def test_failing_rule_raises_rule_error_not_a_wrong_label() -> None:
    eng = _FailingEngine(parse_rules(GOOD, "g.rules"), "failing")
    happy = RoundObservation(emotions={"happy": 0.9, "neutral": 0.1})
    with pytest.raises(RuleError, match=r"g.rules:4:1: rule good failed: ZeroDivisionError: boom in rule"):
        eng.judge(RoundObservation(), ExpressiveState(), "nothing", happy)
    # the session was deleted: the engine keeps working on the next samples
    assert eng.judge(RoundObservation(), ExpressiveState(), "nothing", RoundObservation()).label == "neutral"
    with pytest.raises(RuleError):
        eng.judge(RoundObservation(), ExpressiveState(), "nothing", happy)


def test_sample_reaching_no_label_is_an_error() -> None:
    text = GOOD.replace("rule default priority 99: all(sample) then label neutral\n", "")
    eng = RuleEngine(parse_rules(text, "nolabel.rules"), "nolabel")
    with pytest.raises(RuleError, match="no rule concluded a label"):
        eng.judge(RoundObservation(), ExpressiveState(), "nothing", RoundObservation())


def test_more_than_1024_samples_on_one_engine() -> None:
    """durable_rules allows 1024 live sessions per ruleset; sessions are freed per sample."""
    eng = RuleEngine(parse_rules(GOOD, "g.rules"), "many")
    for i in range(1100):
        eng.judge(
            RoundObservation(),
            ExpressiveState(),
            "nothing",
            RoundObservation(emotions={"happy": (i % 10) / 10 + 0.05, "neutral": 0.5}),
        )
    assert eng.samples == 1100


def test_two_engines_with_the_same_name_are_independent() -> None:
    a = RuleEngine(parse_rules(GOOD, "a.rules"), "same")
    b = RuleEngine(parse_rules(GOOD.replace("then label good", "then label bad"), "b.rules"), "same")
    happy = RoundObservation(emotions={"happy": 0.9, "neutral": 0.1})
    assert a.judge(RoundObservation(), ExpressiveState(), "nothing", happy).label == "good"
    assert b.judge(RoundObservation(), ExpressiveState(), "nothing", happy).label == "bad"

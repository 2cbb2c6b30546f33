"""Counting a script's decisions before it runs (the rounds left a multi-step MPC plans for)."""

from __future__ import annotations

from pathlib import Path

import pytest

from framework.dsl.decisions import decisions_per_talk
from framework.dsl.loader import load_script
from tests.support.paths import ACTIVITY_SCRIPTS, INTERVIEW


def _script(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text('version: "1"\nname: s\n' + body, encoding="utf-8")
    return path


def test_the_shipped_scripts_are_counted() -> None:
    counts = {
        name: decisions_per_talk(load_script(ACTIVITY_SCRIPTS / f"{name}.yaml"))
        for name in ("job_interview", "quiz", "museum_guide")
    }
    assert counts["job_interview"] == 12


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("steps:\n  - decide:\n  - ask: q\n", 1),
        ("steps:\n  - repeat: 3\n    steps:\n      - decide:\n      - decide:\n", 6),
        ("variables:\n  qs: [a, b, c, d]\nsteps:\n  - loop: qs\n    steps:\n      - decide:\n", 4),
        ('steps:\n  - if: "round > 2"\n    then:\n      - decide:\n    else:\n      - decide:\n', 1),
        ('steps:\n  - if: "round > 2"\n    then:\n      - decide:\n', None),
        ('steps:\n  - while: "round < 3"\n    steps:\n      - decide:\n', None),
        (
            "activities:\n  two:\n    steps:\n      - decide:\n      - decide:\n"
            "steps:\n  - run: two\n  - run: two\n",
            4,
        ),
    ],
)
def test_counting(tmp_path: Path, body: str, expected: int | None) -> None:
    assert decisions_per_talk(load_script(_script(tmp_path, body))) == expected


def test_variables_given_from_outside_change_the_count(tmp_path: Path) -> None:
    script = load_script(
        _script(tmp_path, 'variables:\n  n: 2\nsteps:\n  - repeat: "n"\n    steps:\n      - decide:\n')
    )
    assert decisions_per_talk(script) == 2 and decisions_per_talk(script, {"n": 5}) == 5


def test_live_decisions_know_how_many_are_left(tmp_path: Path) -> None:
    from framework.app.session import SessionConfig, run_session

    result = run_session(SessionConfig(script=INTERVIEW, decision="random", transcript=False))
    left = [d.context.rounds_left for d in result.talks[0].decisions]
    assert left == list(range(12, 0, -1))

"""What a script can rely on from simulated perception (issue 10, section 2)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from framework.app.session import SessionConfig, run_session
from framework.core.events import QuestionDetected, SpeechEnded
from framework.interaction.expressive_state import ExpressiveState
from simulator.user.persona_user import create_user


def _run(tmp_path: Path, body: str, **options: object) -> list[dict[str, object]]:
    script = tmp_path / "s.yaml"
    script.write_text('version: "1"\nname: s\n' + body, encoding="utf-8")
    log = tmp_path / "s.jsonl"
    result = run_session(
        SessionConfig(script=script, decision="random", log=log, transcript=False, **options)
    )  # type: ignore[arg-type]
    assert result.ok, [t.error for t in result.talks]
    return [json.loads(line) for line in log.read_text(encoding="utf-8").splitlines()]


def test_the_face_present_at_the_start_is_seen(tmp_path: Path) -> None:
    """The simulated user sits down before the activity starts: a first-step ``wait_for:
    face_found`` returns at once with that event, and ``perception.face_present`` is true."""
    events = _run(
        tmp_path,
        """steps:
  - wait_for: face_found
    timeout: 5
    store: seen
    on_timeout:
      - log: "no face"
  - if: "perception.face_present and seen.type == 'face_found'"
    then:
      - log: "face at start"
    else:
      - log: "no face at start"
""",
    )
    logs = [e["data"]["message"] for e in events if e["type"] == "LogMessage"]
    assert "face at start" in logs and "no face" not in logs
    started = next(e["t"] for e in events if e["type"] == "ActivityStarted")
    finished = next(e["t"] for e in events if e["type"] == "ActivityFinished")
    assert finished == started  # nothing waited: the state already held


def test_a_wait_for_on_a_state_that_does_not_hold_still_waits(tmp_path: Path) -> None:
    events = _run(
        tmp_path,
        """steps:
  - wait_for: face_lost
    timeout: 3
    on_timeout:
      - log: "still there"
""",
    )
    assert [e["data"]["message"] for e in events if e["type"] == "LogMessage"][-1] == "still there"


def test_questions_and_answers_have_text_in_simulation(tmp_path: Path) -> None:
    """``when: "event.text != ''"`` fires, and ``{event.text}`` prints what the user asked."""
    events = _run(
        tmp_path,
        """handlers:
  - name: heard
    on: question_detected
    when: "event.text != ''"
    mode: parallel
    steps:
      - log: "asked: {event.text}"
steps:
  - repeat: 6
    steps:
      - ask: "Tell me about yourself."
""",
        seed=1,
    )
    asked = [
        e["data"]["message"]
        for e in events
        if e["type"] == "LogMessage" and str(e["data"]["message"]).startswith("asked: ")
    ]
    assert asked and all(len(m) > len("asked: ") + 5 for m in asked)
    texts = [e["data"]["text"] for e in events if e["type"] == "SpeechEnded"]
    assert texts and all(texts)


@pytest.mark.parametrize("persona", ["talkative", "reserved", "anxious"])
def test_no_two_questions_at_the_same_instant(persona: str) -> None:
    for seed in range(40):
        user = create_user(persona, None, seed)
        user.start_talk(0, "human")
        for _ in range(13):
            events = user.answer("Why?", ExpressiveState(), "louder")
            times = [t for t, ev in events if isinstance(ev, QuestionDetected)]
            assert len(times) == len(set(times)), (seed, times)
            heard = [ev.text for _, ev in events if isinstance(ev, SpeechEnded)]
            assert all(heard)


def test_texts_do_not_change_the_simulated_behaviour() -> None:
    """The texts come from a generator of their own: emptying the bank changes no timing."""
    import dataclasses

    user = create_user("talkative", None, 5)
    other = create_user("talkative", None, 5)
    other.generator.persona = dataclasses.replace(
        other.profile, phrases={"answers": ("a",), "questions": ("q?",)}
    )
    for u in (user, other):
        u.start_talk(0, "human")
    for _ in range(12):
        a = user.answer("Why?", ExpressiveState(), "louder")
        b = other.answer("Why?", ExpressiveState(), "louder")
        assert [(t, type(ev)) for t, ev in a] == [(t, type(ev)) for t, ev in b]

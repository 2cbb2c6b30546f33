"""Planner behaviour on a scripted robot double: rounds, timeouts, handlers, loops, conditions,
decisions and feedback, sub-activities and includes, failures and cancellation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from framework.core.events import (
    DecisionMade,
    EmotionSample,
    Event,
    FaceFound,
    FeedbackScored,
    GazeSample,
    Message,
    QuestionDetected,
    RoundEnded,
    RoundStarted,
    SpeechEnded,
)
from framework.interaction.observation import observe_round
from framework.interaction.reward import PAPER_REWARD
from framework.runtime.planner import TalkResult
from tests.support.paths import ACTIVITY_SCRIPTS
from tests.support.planner_doubles import (
    RecordingDecision,
    ScriptedRobot,
    answer,
    ensure_builtin_actions,
    run,
    said,
    write,
)

ensure_builtin_actions()
SCRIPTS = ACTIVITY_SCRIPTS


def test_ask_records_a_round_from_question_end_to_silence(tmp_path: Path) -> None:
    f = write(tmp_path, 'steps:\n  - ask: "How are you?"\n')
    ans = answer(4.0, emotion="happy", gaze="down")
    result, robot, msgs = run(f, ScriptedRobot([ans]))
    assert result.status == "completed" and result.error is None
    [r] = result.rounds
    asked_for = 0.25 * 3
    assert (r.round, r.prompt, r.timed_out) == (0, "How are you?", False)
    assert r.start == pytest.approx(asked_for) and r.end == pytest.approx(asked_for + 4.0)
    assert r.observation == observe_round(ans, 4.0)
    assert r.observation.emotions == {"happy": 1.0} and r.observation.silence_detected == 1
    started = [m for m in msgs if isinstance(m.event, RoundStarted)]
    ended = [m for m in msgs if isinstance(m.event, RoundEnded)]
    assert len(started) == len(ended) == 1
    assert ended[0].event.to_dict()["observation"] == r.observation.to_dict()
    assert started[0].time == pytest.approx(r.start) and ended[0].time == pytest.approx(r.end)


def test_ask_timeout_records_what_was_observed(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        'steps:\n  - ask: "Hello?"\n    timeout: 10\n    on_timeout:\n'
        '      - say: "Let us move on."\n  - say: "{last_round.timed_out}"\n',
    )
    never_silent = answer(30.0, silence=False, emotion="sad")
    result, robot, _ = run(f, ScriptedRobot([never_silent]))
    [r] = result.rounds
    assert r.timed_out and r.end - r.start == pytest.approx(10.0)
    assert r.observation.silence_detected == 0 and r.observation.emotions == {"sad": 1.0}
    assert said(robot)[1:] == ["Let us move on.", "true"]
    assert result.duration == pytest.approx(0.25 + 10.0 + 0.25 * 4 + 0.25)


def test_wait_for_with_where_store_and_timeout(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "steps:\n"
        "  - wait_for: emotion_sample\n    where: \"event.emotion == 'happy'\"\n"
        "    timeout: 20\n    store: seen\n"
        '  - say: "saw {seen.emotion} at {seen.time}"\n'
        "  - wait_for: [face_lost, question_detected]\n    timeout: 5\n    store: "
        "nothing_seen\n"
        '    on_timeout:\n      - say: "timeout at {nothing_seen}"\n',
    )
    events = [(1.0, EmotionSample(emotion="sad")), (3.0, EmotionSample(emotion="happy"))]
    result, robot, _ = run(f, events=events)
    assert said(robot) == ["saw happy at 3", "timeout at "]
    assert result.variables["nothing_seen"] is None
    assert result.duration == pytest.approx(3.0 + 0.25 * 4 + 5.0 + 0.25 * 2)


def test_interrupt_handler_answers_question_then_flow_resumes(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "handlers:\n  - name: answer_question\n    on: question_detected\n    steps:\n"
        '      - say: "You asked {event.text}"\n      - say: "Back to the interview."\n'
        'steps:\n  - ask: "Q1"\n  - ask: "Q2"\n  - say: "done"\n',
    )
    answers = [answer(6.0, question="what salary?"), answer(3.0)]
    result, robot, _ = run(f, ScriptedRobot(answers))
    assert said(robot) == ["Q1", "You asked what salary?", "Back to the interview.", "Q2", "done"]
    # the question is counted in the round in which it was asked, answered after that round
    assert result.rounds[0].observation.number_of_question_asked == 1
    assert result.rounds[1].observation.number_of_question_asked == 0
    t_answer = robot.said[1][0]
    assert t_answer == pytest.approx(result.rounds[0].end)


def test_handler_is_not_retriggered_by_its_own_events_and_once(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "handlers:\n"
        "  - name: echo\n    on: robot_speech_started\n    when: \"event.text != 'echo'\"\n"
        '    steps:\n      - say: "echo"\n'
        "  - name: greet_face\n    on: face_found\n    once: true\n    steps:\n      - "
        'say: "hi face"\n'
        'steps:\n  - wait: 10\n  - say: "main"\n',
    )
    events = [(1.0, FaceFound()), (2.0, FaceFound())]
    _, robot, _ = run(f, events=events)
    # 'echo' reacts to the main flow's speech only, not to its own; greet_face fires once
    assert said(robot) == ["hi face", "echo", "main", "echo"]


def test_parallel_handler_runs_alongside_the_main_flow(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "handlers:\n  - name: look\n    on: gaze_sample\n    mode: parallel\n"
        "    when: \"event.direction == 'down'\"\n    steps:\n      - do: gesture\n"
        '        params: {name: "nod_{event.direction}"}\n      - wait: 1\n'
        '      - set: {looked_at: "{event.time}"}\n'
        'steps:\n  - wait: 10\n  - say: "after {looked_at}"\n'
        "variables:\n  looked_at: -1\n",
    )
    events = [
        (2.0, GazeSample(direction="down")),
        (2.5, GazeSample(direction="down")),
        (5.0, GazeSample(direction="down")),
        (6.0, GazeSample(direction="contact")),
    ]
    result, robot, _ = run(f, events=events)
    assert robot.gestures == ["nod_down", "nod_down"]  # 2.5 arrives while the handler still runs
    assert said(robot) == ["after 5"] and result.duration == pytest.approx(10.25 + 0.25)


def test_loops_repeat_while_and_loop_metadata(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "variables:\n  items: [a, b, c]\n  n: 0\n"
        "steps:\n"
        "  - loop: items\n    as: x\n    steps:\n"
        '      - say: "{loop.index}/{loop.length} {x} first={loop.first} last={loop.last}"\n'
        '  - repeat: 2\n    as: k\n    steps:\n      - say: "r{k}"\n'
        '  - while: "n < 100"\n    max_iterations: 3\n    steps:\n'
        '      - set: {n: {expr: "n + 1"}}\n'
        '  - loop: [{a: 1}, {a: 2}]\n    steps:\n      - say: "{item.a * 10}"\n',
    )
    result, robot, msgs = run(f)
    assert said(robot) == [
        "1/3 a first=true last=false",
        "2/3 b first=false last=false",
        "3/3 c first=false last=true",
        "r1",
        "r2",
        "10",
        "20",
    ]
    assert result.variables["n"] == 3
    assert any("max_iterations=3" in getattr(m.event, "message", "") for m in msgs)


def test_conditions_on_variables_and_perception(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "variables:\n  mood: 0\n"
        'steps:\n  - ask: "Q"\n'
        '  - if: "perception.emotion.happy > 0.5 and round == 1"\n    then:\n'
        "      - set: {mood: 1}\n    else:\n      - set: {mood: -1}\n"
        '  - if: "perception.gaze.down >= 0.5 or mood < 0"\n    then:\n      - say: '
        '"look up"\n'
        '    else:\n      - say: "{robot.volume} {perception.last_emotion}"\n',
    )
    happy = answer(4.0, emotion="happy", gaze="contact")
    result, robot, _ = run(f, ScriptedRobot([happy]))
    assert result.variables["mood"] == 1 and said(robot)[-1] == "normal happy"
    sad = answer(4.0, emotion="sad", gaze="down")
    result, robot, _ = run(f, ScriptedRobot([sad]))
    assert result.variables["mood"] == -1 and said(robot)[-1] == "look up"


def test_decide_context_action_and_feedback(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        'steps:\n  - ask: "Q0"\n  - decide:\n    candidates: [louder, slower]\n    '
        "store: choice\n"
        '  - ask: "Q1"\n  - say: "{choice} {decision} {robot.volume}"\n',
    )
    before, after = answer(4.0, emotion="neutral"), answer(4.0, emotion="happy", gaze="down")
    dec = RecordingDecision(["louder"])
    result, robot, msgs = run(f, ScriptedRobot([before, after]), decision=dec)
    [d] = result.decisions
    assert d.round == 1 and d.decision.action == "louder" and robot.adaptive == ["louder"]
    [ctx] = dec.contexts
    assert ctx.observation == result.rounds[0].observation and ctx.candidates == ("louder", "slower")
    assert ctx.robot_state.volume == "normal" and ctx.round == 1
    assert said(robot)[-1] == "louder louder high"
    assert d.feedback is not None and dec.feedbacks == [d.feedback]
    expected = PAPER_REWARD(result.rounds[0].observation, result.rounds[1].observation)
    assert d.feedback.reward == pytest.approx(expected) and expected != 0
    assert d.feedback.label == "good" and d.feedback.after == result.rounds[1].observation
    kinds = [
        type(m.event).__name__
        for m in msgs
        if isinstance(m.event, DecisionMade | FeedbackScored | RoundEnded)
    ]
    assert kinds == ["RoundEnded", "DecisionMade", "RoundEnded", "FeedbackScored"]
    fb = next(m.event for m in msgs if isinstance(m.event, FeedbackScored))
    assert (fb.round, fb.action, fb.label) == (1, "louder", "good")


def test_failing_decision_module_falls_back_to_nothing(tmp_path: Path) -> None:
    f = write(tmp_path, 'steps:\n  - decide:\n  - say: "{decision}"\n')
    result, robot, msgs = run(f, decision=RecordingDecision(fail=True))
    assert result.status == "completed" and said(robot) == ["nothing"]
    assert "decision module failed (RuntimeError: model exploded)" in result.decisions[0].decision.reason
    assert any(getattr(m.event, "level", "") == "error" for m in msgs)


def test_sub_activities_and_includes(tmp_path: Path) -> None:
    (tmp_path / "lib").mkdir()
    write(
        tmp_path,
        'variables:\n  greeting: "Hi"\n  visitor: "lib default"\n'
        'activities:\n  greet:\n    params: {who: "nobody", times: 1}\n    steps:\n'
        '      - repeat: "{times}"\n        steps:\n          - say: "{greeting} {who}"\n'
        'steps:\n  - say: "lib runs for {visitor}"\n',
        name="lib/common.yaml",
    )
    f = write(
        tmp_path,
        'variables:\n  visitor: "Ann"\nsteps:\n  - include: lib/common.yaml\n'
        '  - run: greet\n  - run: greet\n    with: {who: "{visitor}", times: 2}\n',
    )
    result, robot, _ = run(f)
    assert result.status == "completed"
    assert said(robot) == ["lib runs for Ann", "Hi nobody", "Hi Ann", "Hi Ann"]


def test_runtime_error_names_the_step(tmp_path: Path) -> None:
    f = write(tmp_path, 'steps:\n  - say: "start"\n  - say: "{later.x}"\n  - set: {later: {x: 1}}\n')
    result, robot, msgs = run(f)
    assert result.status == "failed" and said(robot) == ["start"]
    assert result.error == f"{f}:5:5: say step: undefined variable 'later'"
    assert msgs[-1].event.to_dict()["status"] == "failed"  # ActivityFinished


def test_runtime_param_check_for_templated_params(tmp_path: Path) -> None:
    f = write(tmp_path, 'variables:\n  pause: "long"\nsteps:\n  - wait: "{pause}"\n')
    result, _, _ = run(f)
    assert result.status == "failed"
    assert result.error == (
        f"{f}:6:5: wait step: action 'wait': parameter 'seconds': 'long' is not of type 'number'"
    )


def test_stop_cancels_cleanly(tmp_path: Path) -> None:
    f = write(tmp_path, 'steps:\n  - wait: 100\n  - say: "never"\n')
    result, robot, msgs = run(f, stop_at=5.0)
    assert result.status == "cancelled" and result.duration == pytest.approx(5.0) and said(robot) == []
    assert msgs[-1].event.to_dict()["status"] == "cancelled"


def test_variables_passed_to_planner_override_defaults(tmp_path: Path) -> None:
    f = write(tmp_path, 'variables:\n  name: "default"\nsteps:\n  - say: "Hello {name}"\n')
    _, robot, _ = run(f, variables={"name": "Alex"})
    assert said(robot) == ["Hello Alex"]


def test_job_interview_end_to_end_is_deterministic() -> None:
    def answers(i: int, text: str) -> list[tuple[float, Event]]:
        ev = answer(
            3.0 + i % 4, emotion=("happy", "neutral", "sad")[i % 3], question="why?" if i == 5 else None
        )
        return ev + [(1.0, SpeechEnded(duration=0.5, text=f"answer {i}"))]

    def once() -> tuple[TalkResult, ScriptedRobot, list[Message]]:
        return run(
            SCRIPTS / "job_interview.yaml",
            ScriptedRobot(answers),
            decision=RecordingDecision(["louder", "slower", "gesture_vivid", "nothing"]),
        )

    result, robot, msgs = once()
    assert result.status == "completed"
    assert [r.round for r in result.rounds] == list(range(13))
    assert [d.round for d in result.decisions] == list(range(1, 13))
    assert all(d.feedback is not None for d in result.decisions)
    assert robot.questions == 13 and len(robot.adaptive) == 12
    assert result.rounds[3].answer == "answer 3"
    assert sum("good question" in t for t in said(robot)) == 1
    assert result.rounds[1].prompt.startswith("Could you start by telling me")
    again = once()[2]
    assert [m.to_json() for m in msgs] == [m.to_json() for m in again]
    assert json.loads(msgs[0].to_json())["type"] == "ActivityStarted"


def test_question_event_outside_rounds_still_triggers_handler(tmp_path: Path) -> None:
    f = write(
        tmp_path,
        "handlers:\n  - name: q\n    on: question_detected\n    steps:\n      - say: "
        '"answer"\n'
        'steps:\n  - wait: 5\n  - say: "next"\n',
    )
    _, robot, _ = run(f, events=[(1.0, QuestionDetected(text="?"))])
    assert said(robot) == ["answer", "next"]

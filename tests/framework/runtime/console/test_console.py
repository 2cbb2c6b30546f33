"""The operator console without a browser: the state model folded from recorded runs, the
script tree, operator command validation (the messages of script validation), the replay log,
the events it records, and ``hri run --console`` / ``hri console`` on the command line."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

from framework.app.session import SessionConfig, run_session
from framework.cli.main import main
from framework.core.errors import ConfigError
from framework.core.events import (
    ActivityFinished,
    DecisionMade,
    EmotionSample,
    Event,
    FaceFound,
    FeedbackScored,
    GazeSample,
    LogMessage,
    Message,
    OperatorCommand,
    OperatorDecision,
    RoundEnded,
    RoundStarted,
    SpeechEnded,
    SpeechStarted,
    StepStarted,
)
from framework.dsl.loader import load_script, validate_file
from framework.runtime.console.commands import (
    ActionCatalog,
    ActionSpec,
    CommandError,
    CommandLimits,
    Decide,
    RunAction,
    Say,
    Seek,
    SetAutonomy,
    Stop,
    TakeControl,
    parse_command,
    registered_actions,
)
from framework.runtime.console.config import ConsoleConfig, StateLimits, parse_bind
from framework.runtime.console.replay import ReplayCursor, ReplayLog
from framework.runtime.console.script_tree import StepMatcher, flat_tree, script_tree
from framework.runtime.console.state import ConsoleState
from framework.runtime.event_log import read_log
from framework.runtime.transcript import Transcript
from tests.support.console_kit import (
    DEADLINE_S,
    SessionThread,
    WsClient,
    run,
    wait_until,
)
from tests.support.paths import ACTIVITY_SCRIPTS, INTERVIEW, REPO_ROOT


def msg(event: Event, t: float = 0.0) -> Message:
    return Message(event.topic, event, t, 0, "test")


@pytest.fixture(scope="module")
def interview(two_talks: Path) -> list[Message]:
    """Two talks of the job interview with a module that scores every candidate and adapts."""
    return read_log(two_talks)


@pytest.fixture(scope="module")
def folded(interview: list[Message]) -> ConsoleState:
    s = ConsoleState(script_tree(load_script(INTERVIEW)))
    for m in interview:
        s.apply(m)
    return s


def nodes(tree: dict[str, Any]) -> list[dict[str, Any]]:
    out, stack = [], [n for s in tree["sections"] for n in s["children"]]
    while stack:
        n = stack.pop()
        out.append(n)
        stack.extend(n["children"])
    return out


# ---------------------------------------------------------------------------- state model
def test_a_recorded_interview_folds_into_decisions_feedback_rewards_adaptations(folded: ConsoleState) -> None:
    s = folded
    assert s.counters["bad"] == 0 and len(s.decisions) == 24
    first = s.decisions[0]
    assert first["module"] == "scoring-test" and first["round"] == 1 and first["proposed"] == first["action"]
    assert len(first["candidates"]) == 14
    scores = [c["score"] for c in first["candidates"]]
    assert scores == sorted(scores, reverse=True) and first["candidates"][0]["name"] == first["action"]
    assert set(first["candidates"][0]["predicted"]) == {"good", "neutral", "bad"}
    assert all(d["feedback"] is not None and d["operator"] is None for d in s.decisions)
    for talk in (0, 1):
        entry = s.talks[talk]
        assert entry["status"] == "completed" and entry["rounds"] == 13 and entry["decisions"] == 12
        assert len(entry["rewards"]) == 12 and sum(entry["labels"].values()) == 12
        assert entry["reward_sum"] == pytest.approx(sum(r[1] for r in entry["rewards"]))
    assert [(a["talk"], a["strategy"], a["added"]) for a in s.adaptations] == [
        (0, "retrain", 12),
        (1, "retrain", 12),
    ]
    policy = s.snapshot()["policy"]
    assert [p["talk"] for p in policy] == [0, 1] and policy[0]["means"] != policy[1]["means"]
    assert s.session["talks"] == 2


def test_the_page_transcript_is_the_terminal_transcript(
    interview: list[Message], folded: ConsoleState
) -> None:
    buf = io.StringIO()
    Transcript(Console(file=buf, width=400, color_system=None)).render(interview)
    terminal = " ".join(buf.getvalue().split())
    lines = list(folded.transcript)
    assert len(lines) == len([row for row in buf.getvalue().splitlines() if row.strip()])
    for line in lines:
        assert line["text"] in terminal, line
    actors = {line["actor"] for line in lines}
    assert {"robot", "user", "decide", "round", "learn"} <= actors


def test_every_step_of_the_run_is_found_in_the_script_tree(
    interview: list[Message], folded: ConsoleState
) -> None:
    tree = script_tree(load_script(INTERVIEW))
    matcher, by_id = StepMatcher(tree), {n["id"]: n for n in nodes(tree)}
    for m in interview:
        if isinstance(m.event, StepStarted):
            nid, path = matcher.match(m.event.kind, m.event.line, m.event.detail)
            assert nid is not None
            assert (by_id[nid]["kind"], by_id[nid]["line"]) == (m.event.kind, m.event.line)
            if m.event.kind == "decide":
                assert by_id[path[-1]]["kind"] == "loop"
    assert sorted(folded.visits.values())[-2:] == [24, 24]  # the decide and the ask of the loop, two talks


def test_perceived_state_live_shares_then_the_rounds_summary() -> None:
    s = ConsoleState()
    s.apply(msg(FaceFound(), 0.0))
    s.apply(msg(RoundStarted(talk=0, round=0), 1.0))
    for d in ("contact", "contact", "down", "contact"):
        ops = s.apply(msg(GazeSample(direction=d), 1.5))
    assert ops[0][0] == "perceived"
    s.apply(msg(EmotionSample(emotion="happy"), 2.0))
    s.apply(msg(SpeechStarted(), 2.0))
    assert s.perceived["user_speaking"] is True and s.perceived["face_present"] is True
    p = dict(s.apply(msg(SpeechEnded(duration=1.5), 3.0))[0][1])
    assert p["gaze"] == {"contact": 0.75, "down": 0.25} and p["emotions"] == {"happy": 1.0}
    assert p["speech_s"] == 1.5 and p["phase"] == "round" and p["user_speaking"] is False
    s.apply(
        msg(
            RoundEnded(
                talk=0,
                round=0,
                observation={
                    "emotions": {"happy": 1.0},
                    "gaze": {"contact": 0.7},
                    "number_of_question_asked": 1,
                },
            ),
            4.0,
        )
    )
    assert s.perceived["phase"] == "ended" and s.perceived["gaze"] == {"contact": 0.7}
    s.apply(msg(GazeSample(direction="up"), 5.0))  # between rounds: not counted
    assert s.perceived["gaze"] == {"contact": 0.7} and s.perceived["last_gaze"] == "up"


def test_an_operator_decision_settles_its_decision_and_the_feedback_is_credited() -> None:
    s = ConsoleState()
    s.apply(
        msg(
            DecisionMade(
                talk=0,
                round=2,
                module="mpc",
                action="faster",
                candidates=["faster", "louder"],
                scores={"faster": 0.9, "louder": -0.5},
            ),
            10.0,
        )
    )
    s.apply(
        msg(
            OperatorDecision(
                talk=0,
                round=2,
                proposed="faster",
                action="louder",
                verdict="replaced",
                autonomy="confirm",
                operator="alice#1",
                waited_s=2.0,
            ),
            12.0,
        )
    )
    d = s.decisions[-1]
    assert (d["proposed"], d["action"], d["operator"]["verdict"]) == ("faster", "louder", "replaced")
    assert s.talks[0]["overrides"] == 1 and s.talks[0]["operator_decisions"] == 1
    s.apply(msg(FeedbackScored(talk=0, round=2, action="louder", reward=-0.4, label="bad"), 20.0))
    assert d["feedback"] == {"reward": -0.4, "label": "bad", "t": 20.0}
    assert s.talks[0]["rewards"][-1] == [2, -0.4, "bad", "louder", True]
    assert any(
        line["text"] == "alice#1 replaced faster with louder after 2.0 s" and line["tone"] == "operator"
        for line in s.transcript
    )
    s.apply(msg(OperatorCommand(command="say", params={"text": "Hello"}, operator="alice#1"), 21.0))
    s.apply(msg(OperatorCommand(command="pause", operator="alice#1"), 22.0))
    snap = s.snapshot()
    assert snap["operator"]["paused"] is True and [c["command"] for c in snap["operator"]["commands"]] == [
        "say",
        "pause",
    ]
    assert snap["transcript"][-2]["text"] == "alice#1: say “Hello”"


def test_the_snapshot_is_bounded_json_and_a_bad_message_is_counted(interview: list[Message]) -> None:
    s = ConsoleState(None, StateLimits(transcript_lines=50, decisions=10, rewards_per_talk=5, recent_steps=5))
    for m in interview:
        s.apply(m)
    snap = s.snapshot()
    json.dumps(snap, allow_nan=False)
    assert len(snap["transcript"]) == 50 and len(snap["decisions"]) == 10 and len(snap["recent_steps"]) == 5
    assert all(len(t["rewards"]) <= 5 for t in snap["talks"])
    assert s.apply(msg(LogMessage(message="x"), math.nan)) == [("counters", s.counters)]
    assert s.counters["bad"] == 1
    nan_scores = {"faster": math.nan, "louder": math.inf}
    s.apply(msg(DecisionMade(talk=0, round=1, action="faster", scores=nan_scores), 1.0))
    json.dumps(s.snapshot(), allow_nan=False)


@pytest.mark.parametrize(
    ("reason", "label", "meaning"),
    [
        ("MPC H=1 (lightgbm, cost quality): best predicted faster", "expected score", "P(good) - P(bad)"),
        ("MPC H=1 (lightgbm, cost p_good): best predicted faster", "P(good)", "probability of a good"),
        ("MPC H=1 (lightgbm, cost reward): best predicted faster", "predicted reward", "Eq. 1 reward of"),
        (
            "MPC H=3 (levels, lightgbm, discount 0.9, change cost 0.01): plan a > b > c value +0.412",
            "plan value",
            "best plan that starts with this action",
        ),
        (
            "MPC H=2 (lightgbm, cost quality, beam 4, discount 0.9): plan a > b value +0.1",
            "plan value",
            "horizon",
        ),
        ("random choice", "score", "the random module's own score"),
    ],
)
def test_the_score_column_says_what_the_number_is(reason: str, label: str, meaning: str) -> None:
    """The default MPC's number is P(good) - P(bad), H>1 a plan value: never an 'expected reward'."""
    s = ConsoleState(None)
    module = "random" if reason == "random choice" else "mpc"
    s.apply(
        msg(DecisionMade(talk=0, round=1, module=module, action="a", scores={"a": 0.5}, reason=reason), 1.0)
    )
    [entry] = s.snapshot()["decisions"]
    assert entry["score_meaning"]["label"] == label and meaning in entry["score_meaning"]["title"]


def test_the_mpc_reasons_the_score_column_recognises() -> None:
    """The reasons above are the MPC's wording: a change there must change the console too."""
    source = (REPO_ROOT / "framework/decision/mpc.py").read_text()
    assert 'reason = f"MPC H=1 ({self._model.name}, cost {cost_name}): best predicted {action}"' in source
    assert 'f"MPC H={self.horizon} (levels, {self._model.name}, discount' in source
    assert 'f"MPC H={self.horizon} ({self._model.name}, cost {cost_name}, beam "' in source


# ---------------------------------------------------------------------------- script tree
def test_the_job_interview_tree() -> None:
    tree = script_tree(load_script(INTERVIEW))
    json.dumps(tree)
    assert [s["title"] for s in tree["sections"]] == ["steps", "handlers"]
    steps = tree["sections"][0]["children"]
    assert [n["kind"] for n in steps] == ["say", "ask", "say", "loop", "say", "do"]
    loop = steps[3]
    assert [n["kind"] for n in loop["children"]] == ["decide", "ask"]
    assert [g["label"] for g in loop["children"][1]["children"]] == ["on_timeout"]
    assert len({n["id"] for n in nodes(tree)}) == len(nodes(tree))
    for path in sorted(ACTIVITY_SCRIPTS.glob("*.yaml")):  # every shipped script
        try:
            script = load_script(path)
        except Exception:  # noqa: BLE001 - fragments meant to be included do not load alone
            continue
        t = script_tree(script)
        assert StepMatcher(t).size == len(nodes(t))


def test_a_step_used_twice_follows_document_order() -> None:
    def n(i: str, kind: str, line: int, label: str, kids: list[Any] | None = None) -> dict[str, Any]:
        return {"id": i, "kind": kind, "line": line, "label": label, "file": "x", "children": kids or []}

    tree = {
        "sections": [
            {
                "title": "steps",
                "children": [
                    n("a", "include", 1, "include g.yaml", [n("a1", "say", 3, "say hi")]),
                    n("b", "say", 2, "say between"),
                    n("c", "include", 4, "include g.yaml", [n("c1", "say", 3, "say hi")]),
                ],
            }
        ]
    }
    m = StepMatcher(tree)
    assert m.match("say", 3, "say hi") == ("a1", ["a"]) and m.match("say", 2, "say between")[0] == "b"
    assert m.match("say", 3, "say hi") == ("c1", ["c"])
    assert m.match("ask", 99, "nothing") == (None, [])
    flat = flat_tree([("say", 2, "b"), ("ask", 1, "a"), ("say", 2, "b")])["sections"][0]["children"]
    assert [n["line"] for n in flat] == [1, 2]


# ---------------------------------------------------------------------------- commands
CATALOG = ActionCatalog(
    [
        ActionSpec(
            "look_at",
            "",
            {
                "type": "object",
                "properties": {"yaw": {"type": "number", "minimum": -2.1, "maximum": 2.1}},
                "required": ["yaw"],
                "additionalProperties": False,
            },
        ),
        ActionSpec("louder", "", adaptive=True),
    ]
)


def parse(**m: Any) -> Any:
    return parse_command(json.dumps(m), CATALOG)[1]


def test_valid_commands_become_typed_values() -> None:
    assert parse(cmd="say", text="  Hello\n there ") == Say("Hello there")
    assert parse(cmd="autonomy", level="confirm", deadline_s=5) == SetAutonomy("confirm", 5.0)
    assert parse(cmd="action", name="look_at", params={"yaw": -1}) == RunAction("look_at", {"yaw": -1})
    assert parse(cmd="decide", proposal="p3", action="louder") == Decide("p3", "louder")
    assert parse(cmd="take_control", force=True, name="alice") == TakeControl(True, "alice")
    assert parse(cmd="stop", confirm=True) == Stop() and parse(cmd="seek", t=12.5) == Seek(12.5)
    with pytest.raises(CommandError) as err:
        parse_command(json.dumps({"id": 41, "cmd": "say", "text": ""}), CATALOG)
    assert err.value.msg_id == 41  # the page can tell which control sent it


@pytest.mark.parametrize(
    ("raw", "expected"),
    [
        ("not json", "not a JSON message"),
        ("[1, 2]", "must be a JSON object"),
        ('{"cmd": "sya"}', "unknown command 'sya' (known: take_control, "),
        ('{"cmd": "say", "text": "a\\u0007b"}', "control characters"),
        ('{"cmd": "say", "text": "' + "x" * 501 + '"}', "too long (501 characters, at most 500)"),
        ('{"cmd": "autonomy", "level": "AUTO"}', "autonomy level must be one of auto, confirm, manual"),
        ('{"cmd": "autonomy", "level": "confirm", "deadline_s": 0}', "between 1 and 600"),
        ('{"cmd": "action", "name": "wave"}', "unknown action 'wave' (registered: look_at, louder;"),
        ('{"cmd": "action", "name": "look_att", "params": {"yaw": 0}}', "did you mean 'look_at'?"),
        (
            '{"cmd": "action", "name": "look_at", "params": {"yaw": "left"}}',
            "action 'look_at': parameter 'yaw': 'left' is not of type 'number'",
        ),
        (
            '{"cmd": "action", "name": "look_at", "params": {"yaw": 0, "roll": 1}}',
            "action 'look_at': unknown parameter 'roll' (allowed: yaw)",
        ),
        (
            '{"cmd": "action", "name": "look_at", "params": {}}',
            "action 'look_at': missing required parameter 'yaw'",
        ),
        ('{"cmd": "action", "name": "look_at", "params": [1]}', "'params' must be an object"),
        ('{"cmd": "stop", "confirm": "yes"}', 'needs "confirm": true'),
        ('{"cmd": "pause", "now": true}', "pause: unknown field(s) now (allowed: none)"),
    ],
)
def test_invalid_commands_are_refused_with_a_clear_message(raw: str, expected: str) -> None:
    with pytest.raises(CommandError) as err:
        parse_command(raw, CATALOG)
    assert expected in str(err.value)


@pytest.mark.parametrize(
    ("raw", "expected"),
    [
        ('{"id": 2, "cmd": "action", "name": "look_at", "params": {"yaw": NaN}}', "NaN is not JSON"),
        ('{"id": 2, "cmd": "action", "name": "look_at", "params": {"yaw": -Infinity}}', "-Infinity is not"),
        ('{"id": 2, "cmd": "action", "name": "look_at", "params": {"yaw": 1e999}}', "out of range"),
        ('{"id": 2, "cmd": "seek", "t": Infinity}', "Infinity is not JSON: numbers must be finite"),
    ],
)
def test_nan_and_infinity_are_refused_with_the_commands_id(raw: str, expected: str) -> None:
    with pytest.raises(CommandError, match="numbers must be finite") as err:
        parse_command(raw, CATALOG)
    assert expected in str(err.value) and err.value.msg_id == 2 and "\n" not in str(err.value)
    with pytest.raises(CommandError, match="parameter 'yaw': nan is not a finite number"):
        CATALOG.validate("look_at", {"yaw": math.nan})  # a caller that parsed it itself


def test_an_oversized_command_is_refused_with_its_id() -> None:
    limits = CommandLimits(max_message_bytes=100)
    with pytest.raises(CommandError, match="message too large") as err:
        parse_command(json.dumps({"id": 7, "cmd": "say", "text": "x" * 200}), CATALOG, limits)
    assert err.value.msg_id == 7
    with pytest.raises(CommandError, match="message too large"):
        parse_command("y" * 1000, CATALOG, limits)


def test_operator_actions_are_checked_exactly_like_script_input(tmp_path: Path) -> None:
    """The console's message for a bad parameter is the one ``hri validate`` prints for a script."""
    catalog = ActionCatalog(registered_actions())
    script = tmp_path / "bad.yaml"
    script.write_text('version: "1"\nname: bad\nsteps:\n  - do: look_at\n    params: {yaw: 5, pitch: 0}\n')
    [problem] = validate_file(script)
    with pytest.raises(CommandError) as err:
        catalog.validate("look_at", {"yaw": 5, "pitch": 0})
    assert str(err.value) == problem.message
    assert problem.message == "action 'look_at': parameter 'yaw': 5 is greater than the maximum of 2.1"
    names = {s.name for s in registered_actions()}
    assert {"say", "gesture", "look_at", "louder", "nothing"} <= names and not {"ask", "wait"} & names
    # NaN passes every JSON Schema bound (each comparison with it is false): refused on its own
    script.write_text(
        'version: "1"\nname: bad\nsteps:\n  - do: look_at\n    params: {yaw: .nan, pitch: -.inf}\n'
    )
    problems = validate_file(script)
    assert [f"{p.line}:{p.col}: {p.message}" for p in problems] == [
        "5:19: action 'look_at': parameter 'yaw': nan is not a finite number",
        "5:32: action 'look_at': parameter 'pitch': -inf is not a finite number",
    ]
    with pytest.raises(CommandError) as err:
        catalog.validate("look_at", {"yaw": math.nan, "pitch": -math.inf})
    assert str(err.value) == "; ".join(p.message for p in problems)


# ---------------------------------------------------------------------------- replay and config
def test_replay_seek_folds_the_log_up_to_a_time(interview: list[Message]) -> None:
    log = ReplayLog.from_messages(interview)
    marks = log.timeline()["marks"]
    kinds = [m["kind"] for m in marks]
    assert kinds.count("talk") == 2 and kinds.count("adaptation") == 2 and kinds.count("decision") == 24
    cursor = ReplayCursor(log, None)
    cursor.seek(log.end)
    assert len(cursor.state.decisions) == 24
    middle = (log.start + log.end) / 2
    cursor.seek(middle)  # backwards: folded again from the start
    assert cursor.state.t <= middle and all(d["t"] <= middle for d in cursor.state.decisions)
    assert 0 < len(cursor.state.decisions) < 24


def test_console_addresses() -> None:
    assert parse_bind("8765") == ("127.0.0.1", 8765) and parse_bind("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_bind("[::1]:9001") == ("::1", 9001)
    for bad in ("host:", "[::1]9000", "x:99999", ":80"):
        with pytest.raises(ConfigError, match="console address"):
            parse_bind(bad)
    with pytest.raises(ConfigError, match="autonomy 'full'"):
        ConsoleConfig(autonomy="full")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- runs and the CLI
def test_hri_run_console_records_every_verdict_and_the_clock_is_the_wall_clock(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "run.jsonl"
    assert (
        main(
            [
                "run",
                str(INTERVIEW),
                "--console",
                "127.0.0.1:0",
                "--speed",
                "400",
                "--decision",
                "random",
                "-q",
                "--log",
                str(log),
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert err.startswith("operator console: http://127.0.0.1:") and "token" not in err
    messages = read_log(log)
    types = [type(m.event).__name__ for m in messages]
    verdicts = [m.event for m in messages if isinstance(m.event, OperatorDecision)]
    assert len(verdicts) == 12 and all(v.verdict == "auto" and v.autonomy == "auto" for v in verdicts)
    assert all(types[i + 1] == "OperatorDecision" for i, t in enumerate(types) if t == "DecisionMade")


def test_the_operator_stops_the_talk_cleanly_and_the_run_ends_there(tmp_path: Path) -> None:
    log = tmp_path / "stopped.jsonl"
    cfg = SessionConfig(
        script=INTERVIEW,
        seed=1,
        decision="random",
        talks=2,
        realtime=True,
        speed=50.0,
        transcript=False,
        log=log,
        operator_console=ConsoleConfig(port=0),
    )

    async def operator(url: str) -> None:
        c = await WsClient.open(url)
        await c.until(lambda m: m["type"] == "snapshot")
        assert (await c.command(cmd="take_control", name="tester"))["type"] == "ack"
        await c.until_control(lambda ctl: ctl["talk_running"])
        assert (await c.command(cmd="stop", confirm=True))["type"] == "ack"
        await c.close()

    with SessionThread(cfg) as session:
        run(operator(f"ws://127.0.0.1:{session.console.port}/ws"))
        result = session.result.result(timeout=DEADLINE_S)
    assert result.stopped_by == "tester#1" and not result.interrupted
    assert [t.status for t in result.talks] == ["cancelled"]  # the second talk never started
    events = [m.event for m in read_log(log)]
    assert [e.command for e in events if isinstance(e, OperatorCommand)] == ["take_control", "stop"]
    assert [e.status for e in events if isinstance(e, ActivityFinished)] == ["cancelled"]


def test_request_stop_from_another_thread_ends_a_real_time_run_as_ctrl_c_does(tmp_path: Path) -> None:
    """What the console benchmark and SessionThread use (they called ``_on_signal()`` without
    its ``signum``: a TypeError in the loop, and the run went on to its end)."""
    log = tmp_path / "stopped.jsonl"
    cfg = SessionConfig(
        script=INTERVIEW, seed=1, decision="random", realtime=True, transcript=False, log=log,
        operator_console=ConsoleConfig(port=0),
    )  # fmt: skip
    with SessionThread(cfg) as session:
        wait_until(lambda: session.console.state.activity is not None, "the talk to start")
        session.session.request_stop()
        result = session.result.result(timeout=DEADLINE_S)  # the talk at speed 1 lasts ~20 minutes
    assert result.interrupted and [t.status for t in result.talks] == ["cancelled"]
    assert [m.event.status for m in read_log(log) if isinstance(m.event, ActivityFinished)] == ["cancelled"]


def test_a_watch_only_console_on_the_virtual_clock_keeps_same_seed_logs_alike(tmp_path: Path) -> None:
    def once(name: str) -> bytes:
        cfg = SessionConfig(
            script=INTERVIEW,
            seed=4,
            decision="random",
            transcript=False,
            log=tmp_path / name,
            operator_console=ConsoleConfig(port=0),
        )
        assert run_session(cfg).ok
        return (tmp_path / name).read_bytes()

    first = once("a.jsonl")
    assert first == once("b.jsonl") and first.count(b'"type":"OperatorDecision"') == 12


def test_console_errors_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert main(["run", str(INTERVIEW), "--console", "robot:http", "-q"]) == 2
    assert "error: --console: console address 'robot:http': expected a port number" in capsys.readouterr().err
    import framework.runtime.console.config as config

    monkeypatch.setattr(config, "WEB_STACK", ("starlette", "no_such_web_package"))
    assert main(["run", str(INTERVIEW), "--console", "-q"]) == 2
    assert (
        "error: the operator console needs no_such_web_package, which are not installed; install them "
        "with: pip install 'adaptive-hri[console]'"
    ) in capsys.readouterr().err
    monkeypatch.undo()
    broken = tmp_path / "broken.jsonl"
    broken.write_text('{"v": 1, "type": "LogMessage", "data": {}}\nnot json\n')
    assert main(["console", str(broken), "--bind", "127.0.0.1:0"]) != 0
    assert f"{broken}:2:1: not JSON (Expecting value)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (["--console-autonomy", "manual"], "error: --console-autonomy needs --console"),
        (["--console-wait"], "error: --console-wait needs --console"),
        (["--console-token-file", "t"], "error: --console-token-file needs --console"),
        (["--console-manual-timeout", "30"], "error: --console-manual-timeout needs --console"),
        # a bad value is reported as such, with or without --console
        (["--console-deadline", "-5", "--console-autonomy", "manual"], "between 1 and 600 seconds (got -5)"),
        (
            ["--console", "--console-deadline", "0"],
            "error: --console-deadline must be between 1 and 600 seconds",
        ),
        (["--console", "--console-deadline", "601"], "between 1 and 600 seconds (got 601)"),
        (["--console", "--console-deadline", "nan"], "between 1 and 600 seconds (got nan)"),
        (["--console", "--console-manual-timeout", "0"], "must be a positive number of seconds (got 0)"),
    ],
)
def test_console_options_are_never_ignored(
    options: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", str(INTERVIEW), "-q", *options]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1, err


def test_one_deadline_range_for_the_command_line_the_config_and_the_page() -> None:
    from framework.runtime.console.config import MAX_DEADLINE_S, MIN_DEADLINE_S

    assert (CommandLimits().min_deadline_s, CommandLimits().max_deadline_s) == (
        MIN_DEADLINE_S,
        MAX_DEADLINE_S,
    )
    page = (REPO_ROOT / "framework/runtime/console/static/index.html").read_text()
    assert f'id="deadline" type="number" min="{MIN_DEADLINE_S:g}" max="{MAX_DEADLINE_S:g}"' in page
    for bad in (0.5, 601.0):
        with pytest.raises(ConfigError, match="must be between 1 and 600 seconds"):
            ConsoleConfig(confirm_deadline_s=bad)
    assert ConsoleConfig(confirm_deadline_s=1).confirm_deadline_s == 1
    assert ConsoleConfig(manual_timeout_s=5, autonomy="manual").manual_timeout_s == 5

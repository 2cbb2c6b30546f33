"""``hri run --robot`` across the libqi boundary: the planner on NaoqiRobot, the simulated user behind
the stand-in robot; the faults of a run (robot lost, Ctrl-C, unreachable, missing service); and
``hri robot serve``.

The paper's full job interview with the MPC deciding is the one long test (speed 40: about 20 s
of wall time); the other runs are short scripts.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from framework.app.session import Session, SessionConfig
from framework.cli.main import main
from framework.core.events import (
    ActivityFinished,
    DecisionMade,
    ErrorEvent,
    FeedbackScored,
    LogMessage,
    QuestionDetected,
    RobotSpeechStarted,
    RoundEnded,
    SpeechEnded,
)
from framework.robots.naoqi.config import ALL_SERVICES
from framework.runtime.event_log import read_log
from simulator.standin import SimulatedPersonDriver
from tests.support.mosquitto import free_port
from tests.support.naoqi_standin import (
    DEADLINE_S,
    SECRET,
    robot_url,
    running_standin,
    spawn_serve,
)
from tests.support.paths import HRI, INTERVIEW, REPO_ROOT

SCRIPT = """\
version: "1"
name: four_questions
steps:
  - say: "Hello."
  - ask: "How are you today?"
    timeout: 60
  - loop: questions
    as: q
    steps:
      - decide:
      - ask: "{q}"
        timeout: 60
  - say: "Goodbye."
variables:
  questions: ["What do you do?", "Why did you come?", "What is next for you?"]
"""

LONG_SPEECH = """\
version: "1"
name: long_speech
steps:
  - say: "{text}"
variables:
  text: "%s"
""" % ("This is a very long explanation that the robot gives before anything else happens. " * 30)


@pytest.fixture
def script(tmp_path: Path) -> Path:
    path = tmp_path / "four.yaml"
    path.write_text(SCRIPT)
    return path


def _log(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


def _wait_until(cond: Any, proc: subprocess.Popen[str], what: str, timeout_s: float = 60.0) -> None:
    """Poll ``cond()`` (a file another process writes) until it holds, bounded; the process must live."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if proc.poll() is not None:
            out, err = proc.communicate(timeout=DEADLINE_S)
            raise AssertionError(f"the run ended (rc {proc.returncode}) before {what}: {out} {err}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s} s")
        time.sleep(0.05)


@contextlib.contextmanager
def _reaped(proc: subprocess.Popen[str]) -> Iterator[subprocess.Popen[str]]:
    """``proc``, killed and reaped at the end if it is still running (a failed test leaves nothing)."""
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=DEADLINE_S)


def _hri_run(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "HRI_BACKGROUND_COMPILE": "0"}
    return subprocess.Popen(
        [*HRI, "run", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
        env=env,
    )


# --------------------------------------------------------------------------- whole runs
def _run_config(script: Path, log: Path, robot: str = "sim") -> SessionConfig:
    # words may reach the robot's side after the end of the speech (separate ALMemory signals): on a
    # loaded machine give them 1.5 clock seconds (37 ms of wall time at speed 40), not 0.5
    options = {} if robot == "sim" else {"asr_grace_s": 1.5}
    return SessionConfig(
        script=script,
        seed=5,
        realtime=True,
        speed=40.0,
        decision="random",
        log=log,
        transcript=False,
        robot=robot,
        robot_options=options,
    )


def _speech(log: Path) -> tuple[list[int], list[str], list[str]]:
    """Per round the questions the MPC sees, then every question's and every utterance's text."""
    messages = read_log(log)
    counts = [
        int(m.event.observation["number_of_question_asked"])
        for m in messages
        if isinstance(m.event, RoundEnded)
    ]
    questions = [m.event.text for m in messages if isinstance(m.event, QuestionDetected)]
    said = [m.event.text for m in messages if isinstance(m.event, SpeechEnded)]
    return counts, questions, said


def test_a_script_across_libqi_the_person_sees_what_the_robot_did(script: Path, tmp_path: Path) -> None:
    log = tmp_path / "run.jsonl"
    with running_standin(SimulatedPersonDriver("talkative", seed=5), speed=40.0) as standin:
        result = Session(_run_config(script, log, robot_url(standin))).run()
    assert result.ok, (result.error, [t.error for t in result.talks])
    talk = result.talks[0]
    assert len(talk.rounds) == 4 and not any(r.timed_out for r in talk.rounds)
    assert all(r.observation.silence_detected == 1 for r in talk.rounds)
    assert len(talk.decisions) == 3
    # no judge on a robot: every decision is scored by the reward alone
    assert all(d.feedback is not None and d.feedback.label is None for d in talk.decisions)
    # what the person behind the stand-in saw is what the robot did, inferred from the NAOqi calls alone
    prompts = [q[0] for q in standin.questions]
    assert prompts == ["How are you today?", "What do you do?", "Why did you come?", "What is next for you?"]
    assert standin.questions[0][2] is None  # no adaptive action before the first answer
    for (prompt, seen, action), decision in zip(standin.questions[1:], talk.decisions, strict=True):
        assert action == decision.decision.action
        expected = decision.context.robot_state.apply(decision.decision.action)
        assert seen.to_dict() == expected.to_dict(), prompt
    events = _log(log)
    sources = {e["data"].get("source") for e in events if str(e["topic"]).startswith("perception/")}
    assert sources == {"naoqi"}
    kinds = {e["type"] for e in events}
    assert {
        "FaceFound",
        "GazeSample",
        "EmotionSample",
        "SpeechStarted",
        "SpeechEnded",
        "SilenceDetected",
        "RoundEnded",
        "DecisionMade",
        "RobotSpeechStarted",
        "RobotStateChanged",
    } <= kinds
    causes = [e["data"]["cause"] for e in events if e["type"] == "RobotStateChanged"]
    assert causes[:2] == ["robot_readback", "talk_start"]  # read back from the robot, then the talk's state
    talks = [v for k, v in standin.robot_events if k == "AdaptiveHRI/TalkStarted"]
    assert talks == [[0, talk_strategy(events)]]
    # the same person, seed and decisions in simulation: the same questions and utterances, so the
    # same number of questions per round for the MPC (each question once, each utterance's text once)
    simulated = tmp_path / "sim.jsonl"
    assert Session(_run_config(script, simulated)).run().ok
    counts, questions, said = _speech(log)
    assert sum(counts) > 0 and (counts, questions, said) == _speech(simulated)


def talk_strategy(events: list[dict[str, Any]]) -> str:
    return str(
        next(
            e["data"]["state"]["gaze_strategy"]
            for e in events
            if e["type"] == "RobotStateChanged" and e["data"]["cause"] == "talk_start"
        )
    )


@pytest.mark.slow
def test_full_job_interview_with_the_mpc_across_libqi(
    small_model: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The paper's 12-question interview, the MPC deciding, the stand-in in its own process."""
    log = tmp_path / "interview.jsonl"
    serve = spawn_serve("--speed", "40", "--seed", "0")
    try:
        rc = main(
            [
                "run",
                str(INTERVIEW),
                "--robot",
                serve.url,
                "--speed",
                "40",
                "--model",
                str(small_model),
                "--log",
                str(log),
                "--quiet",
            ]
        )
    finally:
        code, out, err = serve.stop()
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert code == 0 and "stand-in stopped" in out and "13 questions answered" in out, (out, err)
    messages = read_log(log)
    rounds = [m.event for m in messages if isinstance(m.event, RoundEnded)]
    assert [r.round for r in rounds] == list(range(13))
    assert all(r.observation["silence_detected"] == 1 for r in rounds)
    decisions = [m.event for m in messages if isinstance(m.event, DecisionMade)]
    assert len(decisions) == 12 and {d.module for d in decisions} == {"mpc"}
    assert all(len(d.predicted) == 14 for d in decisions)  # the MPC predicted every candidate
    feedback = [m.event for m in messages if isinstance(m.event, FeedbackScored)]
    assert len(feedback) == 12 and all(f.label is None for f in feedback)
    questions = [m.event for m in messages if isinstance(m.event, RobotSpeechStarted) and m.event.question]
    assert len(questions) == 13
    assert "13 rounds, 12 decisions" in captured.out


# --------------------------------------------------------------------------- faults of a run
def test_robot_lost_mid_interview_ends_the_run_cleanly(script: Path, tmp_path: Path) -> None:
    record = tmp_path / "calls.jsonl"
    serve = spawn_serve("--speed", "20", "--seed", "3", "--record", str(record))
    log = tmp_path / "run.jsonl"

    def asked_twice() -> bool:  # the stand-in records every call as it comes
        return record.exists() and record.read_text().count("AdaptiveHRI/QuestionAsked") >= 2

    try:
        with _reaped(
            _hri_run(
                str(script),
                "--robot",
                serve.url,
                "--speed",
                "20",
                "--decision",
                "random",
                "--log",
                str(log),
                "--quiet",
            )
        ) as proc:
            _wait_until(asked_twice, proc, "the second question")  # round 1: the user is answering
            serve.proc.kill()  # the robot dies
            out, err = proc.communicate(timeout=60)
    finally:
        serve.stop()
    assert proc.returncode == 1, (out, err)
    lines = _lines(err)
    assert len(lines) == 1, err
    messages = read_log(log)  # every line is a complete event: the log was flushed and closed
    ended = [m.event.round for m in messages if isinstance(m.event, RoundEnded)]
    n = len(ended)
    assert n >= 1 and ended == list(range(n))  # at least round 0 was over (usually exactly that)
    where = f"robot lost in talk 0, round {n} ({n} round(s) completed): lost the connection to the robot at "
    assert lines[0].startswith(f"error: {where}"), lines[0]
    stopped = [
        m.event
        for m in messages
        if isinstance(m.event, LogMessage)
        and m.event.level == "error"
        and m.event.message.startswith(f"run stopped: {where}")
    ]
    assert len(stopped) == 1
    assert any(isinstance(m.event, ErrorEvent) and "lost the connection" in m.event.message for m in messages)
    finished = [m.event for m in messages if isinstance(m.event, ActivityFinished)]
    assert len(finished) == 1 and finished[0].status in ("cancelled", "failed")  # the talk was cut short


def test_a_call_that_hangs_at_talk_start_is_logged_and_says_where(
    script: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Like a lost robot: the log says why and where the run stopped, and the talk is marked failed."""
    log = tmp_path / "run.jsonl"
    with running_standin() as standin:
        standin.stall("ALTextToSpeech", "setVolume")  # the first setVolume is the talk's start state
        try:
            rc, out, err = _hri(
                [
                    *("run", str(script), "--robot", robot_url(standin), "--decision", "random"),
                    *("--robot-option", "call_timeout_s=1", "--log", str(log), "--quiet"),
                ],
                capsys,
            )
        finally:
            standin.release()
    where = "robot failed at the start of talk 0: ALTextToSpeech.setVolume did not answer within 1 s"
    assert rc == 1 and len(_lines(err)) == 1 and err.startswith(f"error: {where} - "), err
    messages = read_log(log)
    errors = [m.event for m in messages if isinstance(m.event, ErrorEvent)]
    assert [e.message for e in errors] == ["ALTextToSpeech.setVolume did not answer within 1 s"]
    stopped = [
        m.event.message for m in messages if isinstance(m.event, LogMessage) and m.event.level == "error"
    ]
    assert stopped == [f"run stopped: {where}"]
    finished = [m.event for m in messages if isinstance(m.event, ActivityFinished)]
    assert [(f.talk, f.status) for f in finished] == [(0, "failed")]


def test_ctrl_c_stops_the_robot_speaking_before_exiting(tmp_path: Path) -> None:
    script = tmp_path / "long.yaml"
    script.write_text(LONG_SPEECH)
    record = tmp_path / "calls.jsonl"
    serve = spawn_serve("--speed", "1", "--record", str(record))
    log = tmp_path / "run.jsonl"
    try:
        with _reaped(
            _hri_run(str(script), "--robot", serve.url, "--decision", "random", "--log", str(log), "--quiet")
        ) as proc:
            # the robot speaks for about 6 minutes (real time): interrupt it
            _wait_until(lambda: record.exists() and '"say"' in record.read_text(), proc, "the robot speaks")
            t0 = time.monotonic()
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=60)
            took = time.monotonic() - t0
    finally:
        serve.stop()
    assert proc.returncode == 130, (out, err)
    assert took < 45.0  # nowhere near the 6 minutes of speech
    assert _lines(err)[-1].startswith("interrupted:")
    calls = [json.loads(line) for line in record.read_text().splitlines()]
    names = [(c["service"], c["method"]) for c in calls]
    say = names.index(("ALAnimatedSpeech", "say"))
    assert ("ALTextToSpeech", "stopAll") in names[say + 1 :]
    text = log.read_text()
    assert "interrupted: run stopped by the user" in text and text.endswith("\n")


def _hri(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_unreachable_robot_is_one_line_and_fast(script: Path, capsys: pytest.CaptureFixture[str]) -> None:
    port = free_port()
    t0 = time.monotonic()
    rc, out, err = _hri(
        ["run", str(script), "--robot", f"naoqi+tcp://127.0.0.1:{port}", "--decision", "random"], capsys
    )
    assert rc == 3 and time.monotonic() - t0 < 30.0
    assert len(_lines(err)) == 1, err
    assert err.startswith(f"error: cannot reach the robot at 127.0.0.1:{port} over tcp (")
    assert "refused" in err


def test_the_password_is_never_printed(
    script: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    port = free_port()
    pw = tmp_path / "pw"
    pw.write_text(SECRET + "\n")
    pw.chmod(0o600)
    runs = [
        ["--robot", f"naoqi://nao:{SECRET}@127.0.0.1:{port}"],  # in the URL
        ["--robot", f"naoqi://nao@127.0.0.1:{port}", "--robot-password-file", str(pw)],  # in a file
        ["--robot", f"naoqi://127.0.0.1:{port}?password_file={pw}"],
    ]
    for args in runs:
        rc, out, err = _hri(["run", str(script), "--decision", "random", *args], capsys)
        assert rc == 3 and len(_lines(err)) == 1 and "127.0.0.1" in err, err
        assert SECRET not in out + err and "Zq8" not in out + err
    monkeypatch.setenv("HRI_ROBOT_PASSWORD", SECRET)  # in the environment
    rc, out, err = _hri(
        ["run", str(script), "--decision", "random", "--robot", f"naoqi://127.0.0.1:{port}"], capsys
    )
    assert rc == 3 and SECRET not in out + err


def test_a_robot_without_a_service_is_named(script: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with running_standin(omit=("ALGazeAnalysis",)) as standin:  # = hri robot serve --omit ALGazeAnalysis
        url = robot_url(standin)
        rc, out, err = _hri(["run", str(script), "--robot", url, "--decision", "random"], capsys)
    assert rc == 5, err
    address = url.split("://")[1]
    assert _lines(err) == [f"error: the robot at {address} lacks NAOqi service ALGazeAnalysis (gaze samples)"]
    rc, out, err = _hri(["run", str(script), "--robot", url, "--decision", "random"], capsys)
    assert rc == 3  # and the stopped stand-in is unreachable


def test_tls_to_a_plain_robot_says_what_to_use(script: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with running_standin() as standin:
        port = standin.url.rsplit(":", 1)[1]
        rc, out, err = _hri(
            ["run", str(script), "--decision", "random", "--robot", f"naoqi://nao:{SECRET}@127.0.0.1:{port}"],
            capsys,
        )
    assert rc == 3 and len(_lines(err)) == 1 and "naoqi+tcp://HOST:9559" in err and SECRET not in err


# --------------------------------------------------------------------------- hri robot serve
def test_serve_prints_one_ready_line_and_stops_cleanly_on_sigint() -> None:
    serve = spawn_serve("--speed", "5", "--persona", "anxious", "--individual", "2")
    assert serve.ready.startswith("ready: stand-in Pepper listening on tcp://127.0.0.1:")
    assert "--robot naoqi+tcp://127.0.0.1:" in serve.ready and "--speed 5" in serve.ready
    code, out, err = serve.stop(signal.SIGINT)
    assert code == 0 and _lines(out) == ["stand-in stopped: 0 NAOqi calls, 0 questions answered"], (out, err)
    assert err == ""


def test_serve_refuses_what_it_cannot_serve(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _hri(["robot", "serve", "--omit", "ALGazeAnalysis", "--omit", "ALGazeAnalyzis"], capsys)
    assert (rc, out) == (2, "") and _lines(err) == [
        "error: --omit 'ALGazeAnalyzis': the stand-in hosts no such NAOqi service; did you mean "
        f"'ALGazeAnalysis'? (it hosts {', '.join(sorted(ALL_SERVICES))})"
    ]
    rc, out, err = _hri(["robot", "serve", "--listen", "tcps://127.0.0.1:0"], capsys)
    assert (rc, out) == (2, "") and _lines(err) == [
        "error: --listen 'tcps://127.0.0.1:0': expected tcp://HOST:PORT (a stand-in cannot serve tcps: "
        "libqi-python cannot set a certificate)"
    ]
    for listen, problem in [  # each says what is wrong with the URL given, in its scheme
        ("tcp://127.0.0.1:99999", "tcp port '99999' is not 0-65535"),
        ("tcp://127.0.0.1", "no tcp port"),
        ("udp://127.0.0.1:5", "a stand-in cannot serve udp"),
        ("127.0.0.1:5", "no scheme"),
    ]:
        rc, out, err = _hri(["robot", "serve", "--listen", listen], capsys)
        assert (rc, out) == (2, "") and _lines(err) == [
            f"error: --listen {listen!r}: expected tcp://HOST:PORT ({problem})"
        ], err
    with running_standin() as taken:
        port = taken.url.rsplit(":", 1)[1]
        rc, out, err = _hri(["robot", "serve", "--listen", f"tcp://127.0.0.1:{port}"], capsys)
    assert (rc, out) == (2, "") and len(_lines(err)) == 1, err
    assert err.startswith(f"error: --listen 'tcp://127.0.0.1:{port}': cannot listen there (")
    assert "Address already in use" in err

"""``hri run`` end to end: the job interview on the simulated Pepper, logs, seeds, Ctrl-C,
replay and timeline."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, ClassVar

import pytest

from framework.app.session import SessionConfig, run_session
from framework.cli.main import main
from framework.core.events import (
    ActionExecuted,
    ActivityFinished,
    ActivityStarted,
    DecisionMade,
    FeedbackScored,
    LogMessage,
    Message,
    RobotSpeechStarted,
    RobotStateChanged,
    RoundEnded,
)
from framework.decision.module import DECISION_MODULES, Decision, DecisionContext, DecisionModule, Feedback
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.runtime.event_log import EventLogError, read_log
from tests.support.paths import INTERVIEW, REPO_ROOT


def of(messages: list[Message], kind: type) -> list[Any]:
    return [m.event for m in messages if isinstance(m.event, kind)]


@pytest.fixture(scope="module")
def interview_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = tmp_path_factory.mktemp("run") / "interview.jsonl"
    assert (
        main(["run", str(INTERVIEW), "--decision", "random", "--seed", "3", "--log", str(log), "--quiet"])
        == 0
    )
    return log


def test_job_interview_end_to_end(interview_log: Path) -> None:
    messages = read_log(interview_log)
    questions = [e.text for e in of(messages, RobotSpeechStarted) if e.question]
    assert len(questions) == 13  # the greeting question (round 0) and the 12 interview questions
    assert questions[1].startswith("Could you start by telling me")
    assert questions[12].startswith("Finally, why should we choose you")
    rounds = of(messages, RoundEnded)
    assert [r.round for r in rounds] == list(range(13))
    assert all(r.observation["silence_detected"] == 1 for r in rounds)
    decisions = of(messages, DecisionMade)
    assert [d.round for d in decisions] == list(range(1, 13))  # one decision per question round
    assert all(d.module == "random" and d.action in ADAPTIVE_ACTIONS for d in decisions)
    applied = [e.name for e in of(messages, ActionExecuted) if e.adaptive]
    assert applied == [d.action for d in decisions]  # every decision was executed
    feedback = of(messages, FeedbackScored)
    assert [f.action for f in feedback] == [d.action for d in decisions]
    assert all(f.label in ("good", "neutral", "bad") for f in feedback)
    assert [e.status for e in of(messages, ActivityFinished)] == ["completed"]


def test_the_log_is_complete_and_ordered(interview_log: Path) -> None:
    lines = interview_log.read_text(encoding="utf-8").splitlines()
    messages = read_log(interview_log)
    assert len(lines) == len(messages) > 1000
    assert [m.seq for m in messages] == list(range(1, len(messages) + 1))  # nothing dropped
    times = [m.time for m in messages]
    assert times == sorted(times) and times[-1] > 300  # minutes of virtual time
    assert all(line == m.to_json() for line, m in zip(lines, messages, strict=True))
    assert {m.topic.split("/")[0] for m in messages} >= {"perception", "robot", "planner"}


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path: Path, interview_log: Path) -> None:
    again, other = tmp_path / "again.jsonl", tmp_path / "other.jsonl"
    for seed, path in (("3", again), ("4", other)):
        args = ["run", str(INTERVIEW), "--decision", "random", "--seed", seed, "--log", str(path), "-q"]
        assert main(args) == 0
    assert again.read_bytes() == interview_log.read_bytes()
    assert other.read_bytes() != interview_log.read_bytes()


def test_live_transcript_and_replay_render_the_same(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "live.jsonl"
    # with --log-timings the log has the decisions' compute times the live transcript shows
    assert (
        main(
            [
                "run",
                str(INTERVIEW),
                "--decision",
                "random",
                "--seed",
                "1",
                "--log",
                str(log),
                "--log-timings",
                "--var",
                "candidate=Ana",
                "--var",
                'company="ACME"',
            ]
        )
        == 0
    )
    live = capsys.readouterr().out
    assert "Hello Ana, and welcome to ACME" in live
    assert "robot   asks" in live and "decide  [random" in live and "round 12:" in live
    assert "reward" in live and "session summary" in live
    assert main(["replay", str(log)]) == 0
    replay = capsys.readouterr().out
    assert live.startswith(replay)  # the live run adds only its final one-line summary
    assert len(replay.splitlines()) > 100


def test_timeline_png(tmp_path: Path, interview_log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import matplotlib.image

    (tmp_path / "plots").mkdir()
    out = tmp_path / "plots" / "timeline.png"
    assert main(["timeline", str(interview_log), "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 800 and image.shape[1] > 1200
    assert image[..., :3].std() > 0.05  # something was drawn
    assert main(["timeline", str(interview_log), "--out", str(out), "--talk", "2"]) == 2


@pytest.mark.parametrize("name,magic", [("t.jpg", b"\xff\xd8\xff"), ("t.svg", b"<?xml"), ("t.pdf", b"%PDF")])
def test_timeline_writes_the_format_its_suffix_names(
    tmp_path: Path, interview_log: Path, name: str, magic: bytes
) -> None:
    assert main(["timeline", str(interview_log), "--out", str(tmp_path / name)]) == 0
    assert (tmp_path / name).read_bytes().startswith(magic)


@pytest.mark.parametrize(
    "name,message",
    [
        ("t.bmp", "t.bmp: cannot draw a timeline into '.bmp' files (write one of: "),
        ("timeline", "timeline: cannot draw a timeline into a file without a suffix"),
        ("missing/dir/t.png", "no such directory"),
    ],
)
def test_timeline_refuses_unknown_formats_and_missing_directories(
    tmp_path: Path, interview_log: Path, capsys: pytest.CaptureFixture[str], name: str, message: str
) -> None:
    assert main(["timeline", str(interview_log), "--out", str(tmp_path / name)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written, no directory created


def test_timeline_legends_sit_beside_the_tracks(interview_log: Path) -> None:
    from framework.runtime.event_log import read_log
    from framework.runtime.timeline import timeline_figure

    fig = timeline_figure(read_log(interview_log))
    fig.canvas.draw()
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            assert legend.get_window_extent().x0 >= ax.get_window_extent().x1 - 1, ax.get_ylabel()
    assert fig.axes[0].get_legend() is not None


def test_broken_log_is_reported_with_file_and_line(
    tmp_path: Path, interview_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = interview_log.read_text(encoding="utf-8").splitlines()[:10]
    lines[2] = lines[2][:-5]
    lines[6] = lines[6].replace('"type":"', '"type":"Bogus', 1)
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(EventLogError) as info:
        read_log(bad)
    col = 0
    try:
        json.loads(lines[2])
    except json.JSONDecodeError as exc:  # FILE:LINE:COL like every other error
        col = exc.colno
    assert [p.split(": ")[0] for p in info.value.problems] == [f"{bad}:3:{col}", f"{bad}:7"]
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:3:{col}: not JSON (" in err and f"{bad}:7: unknown event type" in err
    assert "Traceback" not in err


def test_invalid_script_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    script = tmp_path / "broken.yaml"
    script.write_text(
        'version: "1"\nname: broken\nsteps:\n  - say: "Hello"\n  - do: teleport\n', encoding="utf-8"
    )
    log = tmp_path / "never.jsonl"
    assert main(["run", str(script), "--decision", "random", "--log", str(log)]) == 1
    err = capsys.readouterr().err
    assert f"{script}:5:" in err and "teleport" in err and "not running it" in err
    assert not log.exists()


def test_unknown_decision_module_fails_clearly(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(INTERVIEW), "--decision", "oracle", "-q"]) == 2
    err = capsys.readouterr().err
    # one line naming every available module, the built-in optional ones (mpc, remote) included
    assert err.count("\n") == 1 and "unknown decision module 'oracle'" in err
    assert "available: fixed, mpc, random, remote" in err


def test_unknown_script_variable_is_an_error_with_a_did_you_mean(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "never.jsonl"
    assert (
        main(
            [
                "run",
                str(INTERVIEW),
                "--decision",
                "random",
                "-q",
                "--log",
                str(log),
                "--var",
                "candidate=Ana",
                "--var",
                "candidat=Alex",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert (
        err.count("\n") == 1
        and "error: unknown script variable 'candidat'; did you mean 'candidate'? "
        "(job_interview.yaml declares: company, candidate, questions)"
        in err
    )
    assert not log.exists()
    assert main(["run", str(INTERVIEW), "--decision", "random", "-q", "--var", "candidate=Ana"]) == 0


def test_transcript_labels_log_lines_with_their_level(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    script = tmp_path / "levels.yaml"
    script.write_text(
        'version: "1"\nname: levels\nvariables:\n  n: 0\nsteps:\n'
        '  - log: "careful now"\n    level: warning\n  - log: "plain"\n'
        '  - while: "n < 100"\n    max_iterations: 3\n    steps:\n'
        '      - set: {n: {expr: "n + 1"}}\n',
        encoding="utf-8",
    )
    assert main(["run", str(script), "--decision", "random"]) == 0
    lines = capsys.readouterr().out.splitlines()

    def label(text: str) -> str:
        return next(line for line in lines if text in line).split()[1]

    assert label("careful now") == "warning"
    assert label("while loop stopped after max_iterations=3") == "warning"
    assert label("plain") == "info"


class Recording(DecisionModule):
    """Records the lifecycle calls the session and the planner make."""

    name: ClassVar[str] = "recording-test"
    instances: ClassVar[list[Recording]] = []

    def __init__(self, seed: int = 0, person: str = "", step: int = 1) -> None:
        self.seed, self.person, self.step = seed, person, step
        self.calls: list[str] = []
        Recording.instances.append(self)

    async def setup(self) -> None:
        self.calls.append("setup")

    async def decide(self, context: DecisionContext) -> Decision:
        self.calls.append(f"decide:{context.talk}:{context.round}")
        return Decision(
            action=ADAPTIVE_ACTIONS[(context.round * self.step) % len(ADAPTIVE_ACTIONS)],
            scores={"louder": 0.5, "nothing": 0.25},
        )

    async def feedback(self, feedback: Feedback) -> None:
        self.calls.append("feedback")

    async def end_talk(self, talk: int) -> None:
        self.calls.append(f"end_talk:{talk}")

    async def shutdown(self) -> None:
        self.calls.append("shutdown")


def test_talks_lifecycle_and_filtered_kwargs(tmp_path: Path) -> None:
    DECISION_MODULES.register(Recording.name, Recording, replace=True)
    try:
        cfg = SessionConfig(
            script=INTERVIEW,
            seed=11,
            decision=Recording.name,
            decision_options={"step": 3},
            talks=3,
            persona="talkative",
            individual=2,
            transcript=False,
            log=tmp_path / "talks.jsonl",
        )
        result = run_session(cfg)
    finally:
        DECISION_MODULES.unregister(Recording.name)
    module = Recording.instances[-1]
    assert (module.seed, module.person, module.step) == (11, "talkative#2", 3)
    assert result.ok and len(result.talks) == 3
    calls = module.calls
    assert calls[0] == "setup" and calls[-1] == "shutdown"
    assert [c for c in calls if c.startswith("end_talk")] == ["end_talk:0", "end_talk:1", "end_talk:2"]
    assert calls.count("feedback") == 36
    assert calls.index("end_talk:0") < calls.index("decide:1:1")
    messages = read_log(tmp_path / "talks.jsonl")
    assert [e.talk for e in of(messages, ActivityStarted)] == [0, 1, 2]
    strategies = [
        e.state["gaze_strategy"] for e in of(messages, RobotStateChanged) if e.cause == "talk_start"
    ]
    assert strategies == result.gaze_strategies and len(strategies) == 3
    # the same seed draws the same strategies; the script or the config may fix one
    assert (
        run_session(
            SessionConfig(script=INTERVIEW, seed=11, decision="random", talks=3, transcript=False)
        ).gaze_strategies
        == strategies
    )
    fixed = run_session(
        SessionConfig(
            script=INTERVIEW, seed=11, decision="random", talks=2, transcript=False, gaze_strategy="stare"
        )
    )
    assert fixed.gaze_strategies == ["stare", "stare"]


def test_decision_options_the_module_does_not_take_are_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(INTERVIEW), "--decision", "random", "--horizon", "2", "-q"]) == 2
    assert "does not take option 'horizon'" in capsys.readouterr().err


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_stops_cleanly_with_the_log_flushed(tmp_path: Path, sig: int, code: int) -> None:
    """Ctrl-C exits 130, SIGTERM 143 (128 + the signal; before: 130 for both)."""
    log = tmp_path / "interrupted.jsonl"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "framework.cli.main",
            "run",
            str(INTERVIEW),
            "--realtime",
            "--speed",
            "10",
            "--decision",
            "random",
            "--log",
            str(log),
        ],
        cwd=REPO_ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 60
        seen = ""
        while "robot   asks" not in seen and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            seen += line
        assert "robot   asks" in seen, seen
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert "interrupted" in err and "log flushed" in err and "Traceback" not in err
    messages = read_log(log)  # every line is complete and valid
    finished = of(messages, ActivityFinished)
    assert [e.status for e in finished] == ["cancelled"]
    assert any("interrupted" in e.message for e in of(messages, LogMessage))
    assert len(of(messages, RoundEnded)) < 13
    assert json.loads(log.read_text(encoding="utf-8").splitlines()[-1])["v"] == 1


@pytest.mark.parametrize(
    ("argv", "flag", "key"),
    [
        (["--horizon", "2", "--decision-option", "horizon=3"], "--horizon", "horizon"),
        (["--horizon", "2", "--decision-option", "horizon=2"], "--horizon", "horizon"),
        (["--adapt", "--decision-option", "adapt=false"], "--adapt", "adapt"),
        (["--model", "m.hrimodel", "--decision-option", "model=n.hrimodel"], "--model", "model"),
        (["--trust-model", "--decision-option", "trust=true"], "--trust-model", "trust"),
    ],
)
def test_a_flag_and_the_same_decision_option_are_an_error(
    argv: list[str], flag: str, key: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--horizon 2 --decision-option horizon=3`` ran H=2 without a word: one of them was ignored."""
    assert main(["run", str(INTERVIEW), *argv, "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {flag} and --decision-option {key}=") and err.count("\n") == 1
    assert f"both set the decision module's option {key!r}: give one of them" in err

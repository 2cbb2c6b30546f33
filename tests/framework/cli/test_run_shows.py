"""What a run shows (issue 10, section 4): timed-out rounds, adaptation, compute times, setup."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, ClassVar

import pytest
from rich.console import Console

from framework.app.session import SessionConfig, run_session
from framework.cli.main import main
from framework.core.events import DecisionMade, Message, ModelAdapted, RoundEnded
from framework.decision.module import Decision, DecisionContext, DecisionModule, register_decision_module
from framework.learning.training import train_model
from framework.learning.user_models import save_model
from framework.runtime.transcript import Transcript
from tests.support.model_data import small_dataset
from tests.support.paths import INTERVIEW


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


def _render(messages: list[Message]) -> str:
    console = Console(record=True, width=300, color_system=None)
    t = Transcript(console)
    for m in messages:
        t.handle(m)
    return console.export_text()


def test_a_timed_out_round_is_marked_in_the_event_the_transcript_and_the_log(tmp_path: Path) -> None:
    script = tmp_path / "t.yaml"
    script.write_text('version: "1"\nname: t\nsteps:\n  - ask: "Why?"\n    timeout: 0.5\n', encoding="utf-8")
    log = tmp_path / "t.jsonl"
    result = run_session(SessionConfig(script=script, decision="random", log=log, transcript=False))
    assert result.ok and result.talks[0].rounds[0].timed_out
    ended = [e for e in _lines(log) if e["type"] == "RoundEnded"]
    assert [e["data"]["timed_out"] for e in ended] == [True]
    text = _render([Message("planner/round", RoundEnded(round=0, timed_out=True), 1.0, 1)])
    assert "TIMED OUT" in text
    assert "TIMED OUT" not in _render([Message("planner/round", RoundEnded(round=1), 1.0, 1)])


def test_compute_times_are_measured_but_logged_only_with_timings(tmp_path: Path) -> None:
    plain, timed = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    for log, timings in ((plain, False), (timed, True)):
        assert run_session(
            SessionConfig(script=INTERVIEW, decision="random", log=log, transcript=False, log_timings=timings)
        ).ok
    a = [e for e in _lines(plain) if e["type"] == "DecisionMade"]
    b = [e for e in _lines(timed) if e["type"] == "DecisionMade"]
    assert len(a) == len(b) == 12
    assert all("compute_ms" not in e["data"] and len(e["data"]["candidates"]) == 14 for e in a)
    assert all(e["data"]["compute_ms"] >= 0 for e in b)
    # without timings same seed, same bytes (the other fields are equal)
    again = tmp_path / "c.jsonl"
    assert run_session(SessionConfig(script=INTERVIEW, decision="random", log=again, transcript=False)).ok
    assert again.read_bytes() == plain.read_bytes()
    ev = DecisionMade(module="x", action="louder", compute_ms=2.5)
    assert "compute_ms" not in Message("planner/decision", ev, 0.0, 1).to_dict()["data"]
    assert Message("planner/decision", ev, 0.0, 1).to_dict(timings=True)["data"]["compute_ms"] == 2.5
    assert "[x 2.5 ms]" in _render([Message("planner/decision", ev, 0.0, 1)])


def test_adaptation_between_talks_is_published_and_shown(tmp_path: Path) -> None:
    ds = small_dataset(60)
    trained = train_model(ds, "lgbm", params={"n_estimators": 20, "num_leaves": 8})
    path = save_model(trained.model, tmp_path / "m.hrimodel", trained.metadata)
    log = tmp_path / "adapt.jsonl"
    cfg = SessionConfig(
        script=INTERVIEW,
        decision="mpc",
        talks=2,
        log=log,
        transcript=False,
        decision_options={"model": str(path), "adapt": True, "base_dataset": ds},
    )
    assert run_session(cfg).ok
    adapted = [e for e in _lines(log) if e["type"] == "ModelAdapted"]
    assert [(e["data"]["talk"], e["data"]["added"]) for e in adapted] == [(0, 12), (1, 12)]
    assert adapted[1]["data"]["samples"] == 24 and adapted[0]["data"]["base_samples"] == 500
    text = _render(
        [
            Message(
                "planner/adaptation",
                ModelAdapted(
                    talk=0,
                    module="mpc",
                    strategy="retrain",
                    samples=12,
                    added=12,
                    base_samples=500,
                    compute_s=1.25,
                ),
                1.0,
                1,
            )
        ]
    )
    assert "adapted the user model after talk 1 (retrain): 12 samples" in text and "1.2 s" in text


@register_decision_module
class _SlowSetup(DecisionModule):
    """A module whose setup takes a while (as building the default model does)."""

    name: ClassVar[str] = "slow-setup-for-tests"

    async def setup(self) -> None:
        time.sleep(0.6)

    async def decide(self, context: DecisionContext) -> Decision:
        return Decision(action="nothing")


def test_the_summary_reports_the_setup_apart(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(INTERVIEW), "--decision", "slow-setup-for-tests", "-q"]) == 0
    out = capsys.readouterr().out
    assert "preparing the decision module" in out
    wall = float(out.split(" s wall")[0].rsplit(", ", 1)[1])
    assert wall < 0.6 or "plus" in out  # the setup's 0.6 s are not in the run's wall time


def test_the_session_line_comes_before_the_face_found(capsys: pytest.CaptureFixture[str]) -> None:
    """The issue: "face found" (the participant sitting down) was printed before "session:"."""
    assert main(["run", str(INTERVIEW), "--decision", "random", "--seed", "0"]) == 0
    out = capsys.readouterr().out
    assert "session:" in out and "face found" in out, out
    assert out.index("session:") < out.index("face found"), out


def test_the_compile_lock_leaves_no_file_and_serialises(tmp_path: Path) -> None:
    import threading

    from framework.core.locks import file_lock as _file_lock

    lock = tmp_path / ".k.lock"
    order: list[str] = []
    with _file_lock(lock) as got:
        assert got and lock.exists()
        with _file_lock(lock, wait=False) as second:
            assert not second  # held: a non-waiting caller gives up
        t = threading.Thread(target=lambda: _waiter(lock, order))
        t.start()
        time.sleep(0.05)
        order.append("first done")
    t.join(timeout=30)
    assert order == ["first done", "second"] and not lock.exists()


def _waiter(lock: Path, order: list[str]) -> None:
    from framework.core.locks import file_lock as _file_lock

    with _file_lock(lock):
        order.append("second")


def test_a_missing_decision_service_is_reported_once(
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    """--decision remote without a service: every decision falls back, the transcript says so
    on each decision line, and the warning itself comes once, not once per round."""
    import logging

    caplog.set_level(logging.WARNING)
    assert main(["run", str(INTERVIEW), "--decision", "remote"]) == 0
    out = capsys.readouterr().out
    assert out.count("fallback to local fixed policy") == 12
    assert out.count("using the local fixed policy") == 1
    assert not [r for r in caplog.records if "did not take feedback" in r.getMessage()]

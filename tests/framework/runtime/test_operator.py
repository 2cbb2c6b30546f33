"""The planner's operator hook (framework.runtime.operator) with a test double, no web code:
pause at step boundaries, review of decisions (the verdict recorded right after DecisionMade, the
operator's action executed and scored), interventions (say, actions checked like script input,
stop)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path

from framework.core.events import (
    DecisionMade,
    FeedbackScored,
    LogMessage,
    Message,
    OperatorDecision,
    StepStarted,
)
from framework.runtime.operator import Intervention, OperatorVerdict, Proposal, Verdict
from tests.support.planner_doubles import RecordingDecision, ScriptedRobot, answer, run, said, write


class Wizard:
    """An operator double: ``choose`` settles each proposal; ``pause_at`` holds that step
    boundary (counted from 1) for ``pause_s`` seconds of clock time; ``interventions`` are
    handed to the planner one after the other."""

    def __init__(
        self,
        choose: Callable[[Proposal], str] | None = None,
        *,
        pause_at: int = 0,
        pause_s: float = 0.0,
        interventions: tuple[Intervention, ...] = (),
    ) -> None:
        self.choose = choose
        self.pause_at, self.pause_s = pause_at, pause_s
        self.pending = list(interventions)
        self.proposals: list[Proposal] = []
        self.boundaries = 0

    async def checkpoint(self) -> float:
        self.boundaries += 1
        if self.boundaries != self.pause_at:
            return 0.0
        await asyncio.sleep(self.pause_s)  # the virtual clock's loop: clock time
        return self.pause_s

    async def review(self, proposal: Proposal) -> OperatorVerdict:
        self.proposals.append(proposal)
        if self.choose is None:
            return OperatorVerdict.auto(proposal)
        action = self.choose(proposal)
        verdict: Verdict = "approved" if action == proposal.chosen else "replaced"
        return OperatorVerdict(
            action=action,
            proposed=proposal.chosen,
            verdict=verdict,
            autonomy="confirm",
            talk=proposal.talk,
            round=proposal.round,
            operator="alice#1",
            waited_s=1.5,
        )

    async def intervention(self) -> Intervention:
        if not self.pending:
            await asyncio.Event().wait()  # nothing more: wait until the talk ends
        await asyncio.sleep(1.0)
        return self.pending.pop(0)


def kinds(msgs: list[Message], *types: type) -> list[str]:
    return [type(m.event).__name__ for m in msgs if isinstance(m.event, types)]


DECIDE = 'steps:\n  - ask: "Q0"\n  - decide:\n    candidates: [louder, slower]\n  - ask: "Q1"\n'


def test_the_operator_replaces_a_proposal_and_the_replacement_is_executed_and_scored(tmp_path: Path) -> None:
    wizard = Wizard(lambda p: "slower")
    module = RecordingDecision(["louder"])
    robot = ScriptedRobot([answer(4.0), answer(4.0, emotion="happy")])
    result, robot, msgs = run(write(tmp_path, DECIDE), robot, decision=module, operator=wizard)
    [proposal] = wizard.proposals
    assert (proposal.chosen, proposal.candidates, proposal.round, proposal.module) == (
        "louder",
        ("louder", "slower"),
        1,
        "recording",
    )
    assert robot.adaptive == ["slower"]
    assert kinds(msgs, DecisionMade, OperatorDecision, FeedbackScored) == [
        "DecisionMade",
        "OperatorDecision",
        "FeedbackScored",
    ]
    made = next(m.event for m in msgs if isinstance(m.event, DecisionMade))
    verdict = next(m.event for m in msgs if isinstance(m.event, OperatorDecision))
    fed = next(m.event for m in msgs if isinstance(m.event, FeedbackScored))
    assert made.action == "louder"  # the module's proposal, as it made it
    assert (verdict.proposed, verdict.action, verdict.verdict, verdict.operator, verdict.waited_s) == (
        "louder",
        "slower",
        "replaced",
        "alice#1",
        1.5,
    )
    assert fed.action == "slower" and module.feedbacks[0].action == "slower"
    assert result.decisions[0].decision.reason == "replaced by alice#1 (module: louder)"


def test_a_verdict_outside_the_candidates_leaves_the_proposal(tmp_path: Path) -> None:
    wizard = Wizard(lambda p: "gaze_off")
    _, robot, msgs = run(write(tmp_path, DECIDE), decision=RecordingDecision(["louder"]), operator=wizard)
    verdict = next(m.event for m in msgs if isinstance(m.event, OperatorDecision))
    assert robot.adaptive == ["louder"] and (verdict.action, verdict.verdict) == ("louder", "auto")


def test_pause_holds_the_next_step_boundary(tmp_path: Path) -> None:
    f = write(tmp_path, 'steps:\n  - say: "one"\n  - say: "two"\n  - say: "three"\n')
    _, plain, plain_msgs = run(f)
    _, robot, msgs = run(f, operator=Wizard(pause_at=2, pause_s=100.0))
    assert said(robot) == said(plain) == ["one", "two", "three"]
    starts = [m.time for m in msgs if isinstance(m.event, StepStarted)]
    plain_starts = [m.time for m in plain_msgs if isinstance(m.event, StepStarted)]
    assert starts[0] == plain_starts[0] and abs(starts[1] - plain_starts[1] - 100.0) < 1e-6


def test_interventions_say_act_are_checked_like_script_input_and_stop(tmp_path: Path) -> None:
    f = write(tmp_path, 'steps:\n  - say: "hello"\n  - wait: 60\n  - say: "never said"\n')
    wizard = Wizard(
        interventions=(
            Intervention("say", "alice#1", text="Let us take a break."),
            Intervention("action", "alice#1", action="gesture", params={"name": 5}),
            Intervention("action", "alice#1", action="gesture", params={"name": "wave"}),
            Intervention("action", "alice#1", action="no_such_action"),
            Intervention("stop", "alice#1"),
        )
    )
    result, robot, msgs = run(f, operator=wizard)
    assert result.status == "cancelled"
    assert said(robot) == ["hello", "Let us take a break."] and robot.gestures == ["wave"]
    errors = [m.event.message for m in msgs if isinstance(m.event, LogMessage) and m.event.level == "error"]
    assert (
        "operator action 'gesture' (alice#1) failed: action 'gesture': parameter 'name': 5 is not of "
        "type 'string'"
    ) in errors
    assert any("operator action 'no_such_action' (alice#1) failed: unknown action" in e for e in errors)


class AbsentWizard(Wizard):
    """Manual autonomy with nobody at the page: every review waits until the talk ends."""

    async def review(self, proposal: Proposal) -> OperatorVerdict:
        self.proposals.append(proposal)
        await asyncio.Event().wait()
        raise AssertionError("unreachable")


def test_a_talk_stopped_while_a_decision_waits_counts_it_as_the_transcript_does(tmp_path: Path) -> None:
    """The run's summary line said "0 decisions" where the transcript's table said 1."""
    from framework.app.session import TalkOutcome
    from framework.runtime.transcript import Transcript

    wizard = AbsentWizard()
    result, robot, msgs = run(
        write(tmp_path, DECIDE), decision=RecordingDecision(["louder"]), operator=wizard, stop_at=500.0
    )
    assert result.status == "cancelled" and len(wizard.proposals) == 1 and robot.adaptive == []
    assert result.decisions == [] and result.decisions_made == 1  # made, never carried out
    transcript = Transcript(sink=lambda t, actor, text: None)
    for m in msgs:
        transcript.handle(m)
    assert [s.decisions for s in transcript.talks.values()] == [TalkOutcome.of(result).decisions] == [1]

"""The live, human-readable transcript of a session (also used by ``hri replay``).

One line per thing a researcher wants to follow, rendered with rich:

* what the robot says or asks (with the speech duration), its gestures, head moves, gaze
  strategy and every change of its expressive state (``louder: volume normal -> high``);
* what the user does: speech (with its length), questions, silence, face found/lost;
* a per-round summary of the perceived emotions and gaze (from ``RoundEnded``);
* each decision: the module, its latency, the top candidates' predicted scores and the
  choice, followed one round later by its reward (Eq. 1) and, in simulation, its label;
* what the operator of the console did (``hri run --console``): each command, and each
  decision they approved, replaced or chose;
* errors and queue overflows.

Gaze and emotion *samples* are not printed one by one (they are summarised per round), so the
transcript costs a dictionary lookup for the bulk of the events. ``--quiet`` skips it entirely.
The renderer is fed :class:`~framework.core.events.Message` objects, so a live bus and a recorded
JSON Lines log (:func:`framework.runtime.event_log.read_log`) produce the same text. With a
``sink`` the lines go there instead of to the terminal (the operator console shows the same
lines in the browser).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from framework.core.events import (
    ActionExecuted,
    ActivityFinished,
    ActivityStarted,
    DecisionMade,
    ErrorEvent,
    Event,
    FaceFound,
    FaceLost,
    FeedbackScored,
    HeadMoved,
    LogMessage,
    Message,
    ModelAdapted,
    OperatorCommand,
    OperatorDecision,
    OverflowEvent,
    QuestionDetected,
    RobotSpeechStarted,
    RobotStateChanged,
    RoundEnded,
    SilenceDetected,
    SpeechEnded,
)
from framework.core.numbers import format_number
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.interaction.observation import RoundObservation

if TYPE_CHECKING:
    from framework.core.bus import EventBus, Subscription

_STATE_LABELS = {
    "volume": "volume",
    "speech_rate": "rate",
    "pitch": "pitch",
    "gesture_style": "gestures",
    "movements": "movements",
    "gaze": "gaze",
    "gaze_strategy": "gaze strategy",
}
_ACTOR_STYLE = {
    "robot": "bold cyan",
    "user": "bold green",
    "decide": "bold magenta",
    "learn": "bold blue",
    "round": "bold blue",
    "system": "bold red",
    "info": "dim",
    "operator": "bold yellow",
    "debug": "dim",
    "warning": "bold yellow",
    "error": "bold red",
}  # log lines: their level


def _fmt_state_value(v: Any) -> str:
    if isinstance(v, bool):
        return "on" if v else "off"
    return str(v)


def _shares(d: Mapping[str, float], top: int) -> str:
    items = sorted(((k, v) for k, v in d.items() if v > 0), key=lambda kv: (-kv[1], kv[0]))
    if top > 0:
        items = items[:top]
    return ", ".join(f"{k} {v:.0%}" for k, v in items) or "-"


@dataclass
class TalkSummary:
    """What the transcript counted for one talk (for the end-of-run table)."""

    talk: int
    name: str = ""
    status: str = "running"
    rounds: int = 0
    decisions: int = 0
    rewards: list[float] = field(default_factory=list)
    labels: dict[str, int] = field(default_factory=dict)
    start: float = 0.0
    end: float = 0.0


#: Where a transcript's lines go instead of the terminal: ``sink(time, actor, text)``; the
#: actor ``talk`` is the heading of a talk.
LineSink = Callable[[float, str, Text], None]


class Transcript:
    """Renders bus messages as transcript lines on a rich :class:`Console` (or a ``sink``)."""

    def __init__(
        self,
        console: Console | None = None,
        *,
        top: int = 3,
        show_steps: bool = False,
        sink: LineSink | None = None,
    ) -> None:
        self.console = console or Console(highlight=False)
        self.sink = sink
        self.top = top
        self.show_steps = show_steps
        self._state: dict[str, Any] = {}
        self.talks: dict[int, TalkSummary] = {}
        self._talk = 0
        self._handlers: dict[type[Event], Callable[[Message], None]] = {
            ActivityStarted: self._activity_started,
            ActivityFinished: self._activity_finished,
            RobotSpeechStarted: self._robot_speech,
            ActionExecuted: self._action,
            RobotStateChanged: self._state_changed,
            HeadMoved: self._head,
            SpeechEnded: self._user_speech,
            QuestionDetected: self._user_question,
            SilenceDetected: self._silence,
            FaceFound: self._face,
            FaceLost: self._face,
            RoundEnded: self._round_ended,
            DecisionMade: self._decision,
            FeedbackScored: self._feedback,
            ModelAdapted: self._adapted,
            OperatorCommand: self._operator_command,
            OperatorDecision: self._operator_decision,
            ErrorEvent: self._error,
            OverflowEvent: self._overflow,
            LogMessage: self._log,
        }

    # ------------------------------------------------------------------ plumbing
    def attach(self, bus: EventBus) -> Subscription:
        """Follow ``bus`` live (one ordered subscription to every topic)."""
        return bus.on("#", self.handle, name="transcript", maxsize=100_000)

    def handle(self, message: Message) -> None:
        handler = self._handlers.get(type(message.event))
        if handler is not None:
            handler(message)

    def render(self, messages: Iterable[Message]) -> None:
        """Render a recorded session (``hri replay``)."""
        for m in messages:
            self.handle(m)

    def _line(self, t: float, actor: str, body: Text | str) -> None:
        if self.sink is not None:
            self.sink(t, actor, Text(body) if isinstance(body, str) else body)
            return
        if actor == "talk":
            self.console.rule(body, style="dim")
            return
        line = Text(f"{t:9.2f}s ", style="dim")
        line.append(f"{actor:<8}" if len(actor) < 8 else f"{actor} ", style=_ACTOR_STYLE.get(actor, ""))
        if isinstance(body, str):
            line.append(body)
        else:
            line.append_text(body)
        self.console.print(line, overflow="fold")

    def _summary(self) -> TalkSummary:
        s = self.talks.get(self._talk)
        if s is None:
            s = self.talks[self._talk] = TalkSummary(self._talk)
        return s

    # ------------------------------------------------------------------ planner
    def _activity_started(self, m: Message) -> None:
        ev: ActivityStarted = m.event  # type: ignore[assignment]
        self._talk = ev.talk
        s = self._summary()
        s.name, s.start, s.status = ev.name, m.time, "running"
        where = f" ({ev.file})" if ev.file else ""
        self._line(m.time, "talk", Text(f"talk {ev.talk + 1}: {ev.name}{where}", style="bold"))

    def _activity_finished(self, m: Message) -> None:
        ev: ActivityFinished = m.event  # type: ignore[assignment]
        s = self._summary()
        s.status, s.end = ev.status, m.time
        style = "green" if ev.status == "completed" else "yellow" if ev.status == "cancelled" else "red"
        self._line(m.time, "info", Text(f"activity {ev.name!r} {ev.status}", style=style))

    def _round_ended(self, m: Message) -> None:
        ev: RoundEnded = m.event  # type: ignore[assignment]
        self._summary().rounds += 1
        obs = RoundObservation.from_dict(ev.observation)
        body = Text(f"round {ev.round}: ", style="bold")
        if ev.timed_out:
            body.append("TIMED OUT (no silence before the timeout) ", style="bold red")
        body.append("emotions ")
        body.append(_shares(obs.emotions, self.top), style="yellow")
        body.append(" | gaze ")
        body.append(_shares(obs.gaze, self.top), style="yellow")
        n_q = obs.number_of_question_asked
        if n_q:
            body.append(f" | {n_q} user question{'s' if n_q != 1 else ''}")
        body.append(f" | speech {obs.user_speech_time:.2f}")
        self._line(m.time, "round", body)

    def _adapted(self, m: Message) -> None:
        ev: ModelAdapted = m.event  # type: ignore[assignment]
        took = f" in {ev.compute_s:.1f} s" if ev.compute_s > 0 else ""
        base = f" + {ev.base_samples} base samples" if ev.base_samples else ""
        self._line(
            m.time,
            "learn",
            Text(
                f"{ev.module} adapted the user model after talk {ev.talk + 1} "
                f"({ev.strategy}): {ev.samples} samples of this person "
                f"({ev.added} new){base}{took}",
                style="blue",
            ),
        )

    def _decision(self, m: Message) -> None:
        ev: DecisionMade = m.event  # type: ignore[assignment]
        self._summary().decisions += 1
        # the module's compute time (wall clock, also on the virtual clock), else the clock time
        ms = ev.compute_ms or ev.elapsed_ms
        took = f" {ms:.1f} ms" if ms > 0 else ""
        body = Text(f"[{ev.module}{took}] ", style="dim")
        body.append("-> ")
        body.append(ev.action, style="bold magenta")
        if ev.scores:
            ranked = sorted(ev.scores.items(), key=lambda kv: (-kv[1], kv[0]))
            if self.top > 0:
                ranked = ranked[: self.top]
            parts = []
            for name, score in ranked:
                p = ev.predicted.get(name, {})
                extra = f" (good {p['good']:.0%})" if "good" in p else ""
                parts.append(f"{name} {format_number(score, '+.2f')}{extra}")
            label = "   top: " if self.top > 0 and len(ev.scores) > self.top else "   all: "
            body.append(label + " · ".join(parts), style="dim")
        elif ev.reason:
            body.append(f"   ({ev.reason})", style="dim")
        self._line(m.time, "decide", body)

    def _feedback(self, m: Message) -> None:
        ev: FeedbackScored = m.event  # type: ignore[assignment]
        s = self._summary()
        s.rewards.append(ev.reward)
        if ev.label:
            s.labels[ev.label] = s.labels.get(ev.label, 0) + 1
        style = "green" if ev.reward > 0 else "red" if ev.reward < 0 else ""
        body = Text(f"  ↳ {ev.action} (round {ev.round}): reward ")
        body.append(format_number(ev.reward, "+.3f"), style=style)
        if ev.label:
            lstyle = {"good": "green", "bad": "red"}.get(ev.label, "")
            body.append(", label ")
            body.append(ev.label, style=lstyle)
        self._line(m.time, "decide", body)

    # ------------------------------------------------------------------ operator
    def _operator_command(self, m: Message) -> None:
        ev: OperatorCommand = m.event  # type: ignore[assignment]
        who, p = ev.operator or "the operator", ev.params
        if ev.command == "say":
            text = f"{who}: say “{p.get('text', '')}”"
        elif ev.command == "action":
            args = ", ".join(f"{k}={v}" for k, v in dict(p.get("params") or {}).items())
            text = f"{who}: {p.get('name', '?')}({args})"
        elif ev.command == "autonomy":
            deadline = f" (deadline {p['deadline_s']:g} s)" if p.get("deadline_s") else ""
            text = f"{who}: autonomy {p.get('level', '?')}{deadline}"
        else:
            text = {
                "stop": f"{who}: stop the talk",
                "take_control": f"{who} took control",
                "release_control": f"{who} released control"
                + (f" ({p['reason']})" if p.get("reason") else ""),
            }.get(ev.command, f"{who}: {ev.command}")
        self._line(m.time, "operator", Text(text, style="yellow"))

    def _operator_decision(self, m: Message) -> None:
        ev: OperatorDecision = m.event  # type: ignore[assignment]
        if ev.verdict == "auto":
            return  # the module decided: the decision line says it all
        who = ev.operator or "the operator"
        waited = f" after {ev.waited_s:.1f} s" if ev.waited_s else ""
        text = {
            "approved": f"{who} approved {ev.action}{waited}",
            "replaced": f"{who} replaced {ev.proposed} with {ev.action}{waited}",
            "chosen": f"{who} chose {ev.action} (the module proposed {ev.proposed}){waited}",
            "timeout": f"no answer in time: {ev.proposed} stands{waited}",
        }.get(ev.verdict, f"{ev.verdict}: {ev.action}")
        self._line(m.time, "operator", Text(text, style="bold yellow"))

    # ------------------------------------------------------------------ robot
    def _robot_speech(self, m: Message) -> None:
        ev: RobotSpeechStarted = m.event  # type: ignore[assignment]
        body = Text("asks " if ev.question else "says ", style="cyan")
        body.append(f"“{ev.text}”")
        body.append(f"  ({ev.duration:.1f} s)", style="dim")
        self._line(m.time, "robot", body)

    def _action(self, m: Message) -> None:
        ev: ActionExecuted = m.event  # type: ignore[assignment]
        if ev.adaptive:
            return  # shown with the state change it causes
        if ev.name == "gesture":
            style = ev.params.get("style")
            self._line(
                m.time, "robot", f"gesture {ev.params.get('name', '?')}" + (f" ({style})" if style else "")
            )
        else:
            params = ", ".join(f"{k}={v}" for k, v in ev.params.items())
            self._line(m.time, "robot", f"{ev.name}({params})")

    def _state_changed(self, m: Message) -> None:
        ev: RobotStateChanged = m.event  # type: ignore[assignment]
        old = self._state
        new = {k: ev.state[k] for k in _STATE_LABELS if k in ev.state}  # canonical order, as in a log
        new.update((k, v) for k, v in ev.state.items() if k not in new)
        self._state = new
        cause = ev.cause
        if cause == "setup":
            return
        if cause == "talk_start" or not old:
            summary = ", ".join(f"{_STATE_LABELS.get(k, k)} {_fmt_state_value(v)}" for k, v in new.items())
            self._line(m.time, "robot", Text(f"state: {summary}", style="dim"))
            return
        diff = [
            f"{_STATE_LABELS.get(k, k)} {_fmt_state_value(old.get(k))} -> {_fmt_state_value(v)}"
            for k, v in new.items()
            if old.get(k) != v
        ]
        what = ", ".join(diff) if diff else "no change"
        if cause in ADAPTIVE_ACTIONS:
            body = Text("adapts ", style="cyan")
            body.append(cause, style="bold")
            body.append(f": {what}")
        else:
            body = Text(f"{cause or 'state'}: {what}")
        self._line(m.time, "robot", body)

    def _head(self, m: Message) -> None:
        ev: HeadMoved = m.event  # type: ignore[assignment]
        self._line(
            m.time,
            "robot",
            Text(
                f"looks at yaw {format_number(ev.yaw, '+.2f')}, pitch {format_number(ev.pitch, '+.2f')}",
                style="dim",
            ),
        )

    # ------------------------------------------------------------------ user
    def _user_speech(self, m: Message) -> None:
        ev: SpeechEnded = m.event  # type: ignore[assignment]
        body = Text("says ", style="green")
        if ev.text:
            body.append(f"“{ev.text}”")
            body.append(f"  ({ev.duration:.1f} s)", style="dim")
        else:
            body.append(f"something for {ev.duration:.1f} s")
        self._line(m.time, "user", body)

    def _user_question(self, m: Message) -> None:
        ev: QuestionDetected = m.event  # type: ignore[assignment]
        body = Text("asks ", style="bold green")
        body.append(f"“{ev.text}”" if ev.text else "a question")
        self._line(m.time, "user", body)

    def _silence(self, m: Message) -> None:
        ev: SilenceDetected = m.event  # type: ignore[assignment]
        self._line(m.time, "user", Text(f"silent ({ev.duration:.1f} s): answer over", style="dim"))

    def _face(self, m: Message) -> None:
        found = isinstance(m.event, FaceFound)
        self._line(
            m.time, "user", Text("face found" if found else "face lost", style="dim" if found else "yellow")
        )

    # ------------------------------------------------------------------ system
    def _error(self, m: Message) -> None:
        ev: ErrorEvent = m.event  # type: ignore[assignment]
        where = f" (on {ev.topic_of_event})" if ev.topic_of_event else ""
        self._line(m.time, "system", Text(f"error in {ev.source}{where}: {ev.message}", style="red"))

    def _overflow(self, m: Message) -> None:
        ev: OverflowEvent = m.event  # type: ignore[assignment]
        self._line(
            m.time,
            "system",
            Text(f"subscriber {ev.subscriber} dropped {ev.dropped} message(s) ({ev.policy})", style="yellow"),
        )

    def _log(self, m: Message) -> None:
        ev: LogMessage = m.event  # type: ignore[assignment]
        style = {"warning": "yellow", "error": "red"}.get(ev.level, "")
        level = ev.level if ev.level in ("debug", "warning", "error") else "info"
        self._line(m.time, level, Text(ev.message, style=style))

    # ------------------------------------------------------------------ end of run
    def print_summary(self) -> None:
        """A table per talk: status, rounds, decisions, reward (sum, mean) and labels."""
        if not self.talks:
            return
        names = sorted({s.name for s in self.talks.values() if s.name})
        table = Table(title=f"session summary: {', '.join(names)}", title_justify="left", show_edge=False)
        numeric = ("rounds", "decisions", "reward Σ", "mean")
        for col in ("talk", "status", *numeric, "labels"):
            table.add_column(col, justify="right" if col in numeric else "left")
        for s in sorted(self.talks.values(), key=lambda s: s.talk):
            total = sum(s.rewards)
            mean = total / len(s.rewards) if s.rewards else 0.0
            labels = " ".join(f"{k}:{v}" for k, v in sorted(s.labels.items())) or "-"
            table.add_row(
                str(s.talk + 1),
                s.status,
                str(s.rounds),
                str(s.decisions),
                format_number(total, "+.2f"),
                format_number(mean, "+.3f"),
                labels,
            )
        self.console.print(table)

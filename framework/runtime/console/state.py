"""The console's state model: what the page shows, folded from a run's bus messages.

:class:`ConsoleState` folds :class:`~framework.core.events.Message` objects (live from the bus,
or from a recorded log) into bounded state: the activity and talks, the current round and step,
the robot's expressive state, the perceived state (the emotion and gaze shares of the running
round, face present, speaking), the decisions (candidates with predicted reaction and expected
score, the proposal, the action taken and who settled it, one round later reward and label),
the reward curve per talk, the mean expected score per candidate per talk (how the module's
valuation moved between talks), model adaptations, operator commands, and the transcript - the
lines of :class:`~framework.runtime.transcript.Transcript`, the terminal's wording.

:meth:`ConsoleState.apply` returns *ops*, the changes one message made, which the server pushes
to the browsers; :meth:`ConsoleState.snapshot` is the whole state for a new browser (or one
that fell behind). Both use the same shapes, so the page has one renderer::

    ("activity", {...})   replace        ("decision", {...})   upsert by "id"
    ("talk", {...})       upsert by talk ("line", {...})       append to the transcript
    ("round", {...})      replace        ("adaptation", {...}) append
    ("step", {...})       replace; sets visits[node]            ("policy", {...}) upsert by talk
    ("robot", {...})      replace        ("operator", {...})   replace
    ("perceived", {...})  replace        ("counters", {...})   replace
    ("session", {...})    replace

Everything is bounded (:class:`StateLimits`): a long run costs constant memory and a new
browser gets a snapshot of bounded size. :meth:`apply` never raises: a message it cannot fold
is counted (``counters.bad``) and ignored, so a bad event cannot break the run.
"""

from __future__ import annotations

import logging
import math
import re
from collections import Counter, deque
from collections.abc import Callable, Mapping
from typing import Any

from rich.text import Text

from framework.core.events import (
    ActionExecuted,
    ActivityFinished,
    ActivityStarted,
    DecisionMade,
    EmotionSample,
    ErrorEvent,
    Event,
    FaceFound,
    FaceLost,
    FeedbackScored,
    GazeSample,
    HeadMoved,
    LogMessage,
    Message,
    ModelAdapted,
    OperatorCommand,
    OperatorDecision,
    OverflowEvent,
    QuestionDetected,
    RobotSpeechFinished,
    RobotSpeechStarted,
    RobotStateChanged,
    RoundEnded,
    RoundStarted,
    SpeechEnded,
    SpeechStarted,
    StepStarted,
)
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.runtime.console.config import StateLimits
from framework.runtime.console.script_tree import StepMatcher
from framework.runtime.transcript import Transcript
from framework.runtime.world_state import WorldState

log = logging.getLogger("adaptive_hri.console")

Op = tuple[str, Any]

_STATE_ORDER = ("volume", "speech_rate", "pitch", "gesture_style", "movements", "gaze", "gaze_strategy")
_TALKS_RE = re.compile(r"(\d+) talk\(s\)")
_BY_OPERATOR = ("approved", "replaced", "chosen")


def finite(x: Any) -> float | None:
    """``x`` as a float, or None if it is not a finite number (JSON has no NaN)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    f = float(x)
    return f if math.isfinite(f) else None


#: What the MPC's candidate scores are, recognised from its ``reason`` (``MPC H=1 (model, cost
#: quality): ...``): column header and explanation. Decision events carry no unit of their own.
_MPC_SCORES: tuple[tuple[re.Pattern[str], str, str], ...] = (
    (
        re.compile(r"^MPC H=1 \(.*cost quality\b"),
        "expected score",
        "the predicted reaction's expected label value, P(good) - P(bad) with the default label "
        "values (option 'label_values'); not an Eq. 1 reward",
    ),
    (
        re.compile(r"^MPC H=1 \(.*cost p_good\b"),
        "P(good)",
        "the predicted probability of a good reaction; not an Eq. 1 reward",
    ),
    (
        re.compile(r"^MPC H=1 \(.*cost reward\b"),
        "predicted reward",
        "the Eq. 1 reward of the change to the transition model's predicted state",
    ),
    (
        re.compile(r"^MPC H=\d+ \(levels\b"),
        "plan value",
        "the value of the best plan that starts with this action: discounted predicted Eq. 1 "
        "levels over the horizon and the rest of the talk, minus change costs; not a one-round reward",
    ),
    (
        re.compile(r"^MPC H=\d+ \("),
        "plan value",
        "the discounted sum, over the horizon, of the cost function of the predicted reactions of "
        "the best plan that starts with this action; not an Eq. 1 reward",
    ),
)


def score_meaning(module: str, reason: str) -> dict[str, str]:
    """``{"label", "title"}``: what a decision's candidate scores are, for the page's column."""
    for pattern, label, title in _MPC_SCORES:
        if pattern.search(reason):
            return {"label": label, "title": title}
    who = f"the {module} module" if module else "the decision module"
    return {"label": "score", "title": f"{who}'s own score of each candidate (higher is preferred)"}


def _finite_dict(d: Any) -> dict[str, float]:
    if not isinstance(d, Mapping):
        return {}
    return {str(k): f for k, v in d.items() if (f := finite(v)) is not None}


def _shares(counts: Mapping[str, int]) -> dict[str, float]:
    total = sum(counts.values())
    return {k: c / total for k, c in counts.items()} if total else {}


def _tone(ev: Event) -> str:
    """How the page colours the transcript line(s) of ``ev``."""
    if isinstance(ev, ActivityStarted):
        return "heading"
    if isinstance(ev, ActivityFinished):
        return {"completed": "good", "cancelled": "warn"}.get(ev.status, "error")
    if isinstance(ev, FeedbackScored):
        return "good" if ev.reward > 0 else "bad" if ev.reward < 0 else ""
    if isinstance(ev, RobotStateChanged):
        return "adapt" if ev.cause in ADAPTIVE_ACTIONS else "dim"
    if isinstance(ev, RobotSpeechStarted):
        return "question" if ev.question else ""
    if isinstance(ev, LogMessage):
        return {"warning": "warn", "error": "error", "debug": "dim"}.get(ev.level, "")
    if isinstance(ev, RoundEnded):
        return "warn" if ev.timed_out else ""
    tones: dict[type, str] = {
        DecisionMade: "decision",
        ModelAdapted: "adapt",
        QuestionDetected: "question",
        FaceLost: "warn",
        ErrorEvent: "error",
        OverflowEvent: "warn",
        OperatorCommand: "operator",
        OperatorDecision: "operator",
    }
    return tones.get(
        type(ev), "dim" if type(ev).__name__ in ("SilenceDetected", "FaceFound", "HeadMoved") else ""
    )


class ConsoleState:
    """The bounded state model (see the module docs)."""

    def __init__(self, tree: Mapping[str, Any] | None = None, limits: StateLimits | None = None) -> None:
        self.limits = lim = limits or StateLimits()
        self.matcher = StepMatcher(tree)
        self.revision = 0
        self.events = 0
        self.t = 0.0
        self.session: dict[str, Any] = {"text": "", "talks": None}
        self.activity: dict[str, Any] | None = None
        self.talks: dict[int, dict[str, Any]] = {}
        self.round: dict[str, Any] | None = None
        self.step: dict[str, Any] | None = None
        self.visits: dict[str, int] = {}
        self.recent_steps: deque[dict[str, Any]] = deque(maxlen=lim.recent_steps)
        self.robot: dict[str, Any] = {
            "state": {},
            "cause": "",
            "changed": [],
            "speaking": False,
            "text": "",
            "question": False,
            "head": None,
            "gesture": None,
            "t": 0.0,
        }
        self.world = WorldState()
        self.perceived: dict[str, Any] = self._perceived_blank(0, -1, "idle")
        self._gaze: Counter[str] = Counter()
        self._emotion: Counter[str] = Counter()
        self._speech_s = 0.0
        self._questions = 0
        self.decisions: deque[dict[str, Any]] = deque(maxlen=lim.decisions)
        self._n_decisions = 0
        self.transcript: deque[dict[str, Any]] = deque(maxlen=lim.transcript_lines)
        self._n_lines = 0
        self._lines: list[Op] = []
        self._current: Event | None = None
        self._transcript = Transcript(top=3, sink=self._on_line)
        self.adaptations: deque[dict[str, Any]] = deque(maxlen=lim.adaptations)
        self.policy: dict[int, dict[str, list[float]]] = {}
        self.operator: dict[str, Any] = {"autonomy": "auto", "paused": False, "controller": ""}
        self._commands: deque[dict[str, Any]] = deque(maxlen=lim.operator_commands)
        self.counters: dict[str, int] = {"events": 0, "bad": 0, "errors": 0, "bus_dropped": 0}
        self._talk = 0
        self._handlers: dict[type[Event], Callable[[float, Any], list[Op]]] = {
            ActivityStarted: self._activity_started,
            ActivityFinished: self._activity_finished,
            StepStarted: self._step_started,
            RoundStarted: self._round_started,
            RoundEnded: self._round_ended,
            DecisionMade: self._decision_made,
            FeedbackScored: self._feedback,
            OperatorDecision: self._operator_decision,
            OperatorCommand: self._operator_command,
            ModelAdapted: self._model_adapted,
            RobotStateChanged: self._robot_state,
            RobotSpeechStarted: self._robot_speech,
            RobotSpeechFinished: self._robot_speech_finished,
            HeadMoved: self._head,
            ActionExecuted: self._action,
            GazeSample: self._gaze_sample,
            EmotionSample: self._emotion_sample,
            FaceFound: self._face,
            FaceLost: self._face,
            SpeechStarted: self._speech_started,
            SpeechEnded: self._speech_ended,
            QuestionDetected: self._question,
            LogMessage: self._log,
            ErrorEvent: self._error,
            OverflowEvent: self._overflow,
        }

    # ------------------------------------------------------------------ entry points
    def apply(self, message: Message) -> list[Op]:
        """Fold one message in; the ops it caused (none for most samples). Never raises."""
        self.events += 1
        self.counters["events"] = self.events
        try:
            ev = message.event
            t = finite(message.time)
            if t is None:
                raise ValueError("no clock time")
            self.t = max(self.t, t)
            if message.topic.startswith("perception/"):
                self.world.feed(message)
            handler = self._handlers.get(type(ev))
            ops = handler(t, ev) if handler is not None else []
            self._lines, self._current = [], ev
            self._transcript.handle(message)
            if self._lines:
                ops.extend(self._lines)
                self._lines = []
        except Exception as exc:  # noqa: BLE001 - a bad event must never reach the producer
            self.counters["bad"] += 1
            if self.counters["bad"] in (1, 10, 100) or self.counters["bad"] % 1000 == 0:
                log.warning(
                    "console: ignored %d event(s) it could not show, last: %s: %s",
                    self.counters["bad"],
                    type(exc).__name__,
                    exc,
                )
            return [("counters", dict(self.counters))]
        if ops:
            self.revision += 1
        return ops

    def snapshot(self) -> dict[str, Any]:
        """The whole state (JSON-serialisable), in the shapes of the ops."""
        return {
            "rev": self.revision,
            "t": self.t,
            "events": self.events,
            "session": dict(self.session),
            "activity": self.activity,
            "talks": [self.talks[k] for k in sorted(self.talks)],
            "round": self.round,
            "step": self.step,
            "visits": dict(self.visits),
            "recent_steps": list(self.recent_steps),
            "robot": self.robot,
            "perceived": self.perceived,
            "decisions": list(self.decisions),
            "transcript": list(self.transcript),
            "adaptations": list(self.adaptations),
            "policy": [self._policy_payload(k) for k in sorted(self.policy)],
            "operator": self._operator_payload(),
            "counters": dict(self.counters),
        }

    # ------------------------------------------------------------------ helpers
    def _text(self, s: Any) -> str:
        text = " ".join(str(s).split())
        n = self.limits.text_chars
        return text if len(text) <= n else text[: n - 1] + "…"

    def _on_line(self, t: float, actor: str, text: Text) -> None:
        """A transcript line (the terminal's wording) of the message being applied."""
        self._n_lines += 1
        line = {
            "i": self._n_lines,
            "t": t,
            "actor": actor,
            "text": self._text(text.plain),
            "tone": _tone(self._current) if self._current is not None else "",
        }
        self.transcript.append(line)
        self._lines.append(("line", line))

    def _talk_entry(self, talk: int) -> dict[str, Any]:
        entry = self.talks.get(talk)
        if entry is None:
            entry = self.talks[talk] = {
                "talk": talk,
                "name": "",
                "file": "",
                "status": "running",
                "start": self.t,
                "end": None,
                "rounds": 0,
                "decisions": 0,
                "reward_sum": 0.0,
                "labels": {},
                "rewards": [],
                "overrides": 0,
                "operator_decisions": 0,
            }
            while len(self.talks) > self.limits.talks:
                del self.talks[min(self.talks)]
        return entry

    @staticmethod
    def _perceived_blank(talk: int, rnd: int, phase: str) -> dict[str, Any]:
        return {
            "talk": talk,
            "round": rnd,
            "phase": phase,
            "emotions": {},
            "gaze": {},
            "samples": {"gaze": 0, "emotion": 0},
            "face_present": None,
            "user_speaking": False,
            "last_emotion": "",
            "last_gaze": "",
            "questions": 0,
            "speech_s": 0.0,
            "observation": None,
        }

    def _perceived_op(self) -> Op:
        p = self.perceived
        w = self.world
        p.update(
            face_present=w.face_present if "face_present" in w.since else None,
            user_speaking=w.user_speaking,
            last_emotion=w.last_emotion,
            last_gaze=w.last_gaze,
        )
        if p["phase"] == "round":
            p["emotions"] = _shares(self._emotion)
            p["gaze"] = _shares(self._gaze)
            p["samples"] = {"gaze": sum(self._gaze.values()), "emotion": sum(self._emotion.values())}
            p["questions"] = self._questions
            p["speech_s"] = round(self._speech_s, 3)
        return ("perceived", dict(p))

    def _find_decision(
        self, talk: int, rnd: int, pred: Callable[[dict[str, Any]], bool]
    ) -> dict[str, Any] | None:
        d: dict[str, Any]
        for d in reversed(self.decisions):
            if d["talk"] == talk and d["round"] == rnd and pred(d):
                return d
        return None

    def _policy_payload(self, talk: int) -> dict[str, Any]:
        sums = self.policy.get(talk, {})
        n = max((int(v[1]) for v in sums.values()), default=0)
        return {"talk": talk, "n": n, "means": {a: v[0] / v[1] for a, v in sorted(sums.items()) if v[1]}}

    def _operator_payload(self) -> dict[str, Any]:
        return {**self.operator, "commands": list(self._commands)}

    # ------------------------------------------------------------------ planner
    def _activity_started(self, t: float, ev: ActivityStarted) -> list[Op]:
        self._talk = ev.talk
        self.matcher.reset()
        self.activity = {
            "name": ev.name,
            "file": ev.file,
            "talk": ev.talk,
            "status": "running",
            "start": t,
            "end": None,
        }
        entry = self._talk_entry(ev.talk)
        entry.update(name=ev.name, file=ev.file, status="running", start=t, end=None)
        self.round = None
        self.perceived = self._perceived_blank(ev.talk, -1, "idle")
        return [("activity", self.activity), ("talk", entry), self._perceived_op()]

    def _activity_finished(self, t: float, ev: ActivityFinished) -> list[Op]:
        entry = self._talk_entry(ev.talk)
        entry.update(status=ev.status, end=t)
        ops: list[Op] = [("talk", entry)]
        if self.activity is not None and self.activity.get("talk") == ev.talk:
            self.activity = {**self.activity, "status": ev.status, "end": t}
            ops.append(("activity", self.activity))
        return ops

    def _step_started(self, t: float, ev: StepStarted) -> list[Op]:
        node, path = self.matcher.match(ev.kind, ev.line, ev.detail)
        visits = 0
        if node is not None:
            visits = self.visits[node] = self.visits.get(node, 0) + 1
        self.step = {
            "kind": ev.kind,
            "line": ev.line,
            "detail": self._text(ev.detail),
            "t": t,
            "node": node,
            "path": path,
            "visits": visits,
            "talk": self._talk,
        }
        self.recent_steps.append(self.step)
        return [("step", self.step)]

    def _round_started(self, t: float, ev: RoundStarted) -> list[Op]:
        self.round = {"talk": ev.talk, "round": ev.round, "state": "running", "start": t, "end": None}
        self._gaze.clear()
        self._emotion.clear()
        self._speech_s, self._questions = 0.0, 0
        self.perceived = self._perceived_blank(ev.talk, ev.round, "round")
        return [("round", self.round), self._perceived_op()]

    def _round_ended(self, t: float, ev: RoundEnded) -> list[Op]:
        obs = ev.observation if isinstance(ev.observation, Mapping) else {}
        start = self.round["start"] if self.round and self.round.get("round") == ev.round else None
        self.round = {
            "talk": ev.talk,
            "round": ev.round,
            "state": "ended",
            "start": start,
            "end": t,
            "timed_out": ev.timed_out,
        }
        p = self.perceived
        p.update(
            talk=ev.talk,
            round=ev.round,
            phase="ended",
            emotions=_finite_dict(obs.get("emotions")),
            gaze=_finite_dict(obs.get("gaze")),
            questions=int(obs.get("number_of_question_asked", self._questions) or 0),
            speech_s=round(self._speech_s, 3),
            observation={k: v for k, v in obs.items() if k not in ("emotions", "gaze")},
        )
        entry = self._talk_entry(ev.talk)
        entry["rounds"] += 1
        return [("round", self.round), self._perceived_op(), ("talk", entry)]

    def _decision_made(self, t: float, ev: DecisionMade) -> list[Op]:
        scores = _finite_dict(ev.scores)
        predicted = {str(k): _finite_dict(v) for k, v in ev.predicted.items()}
        names = list(ev.candidates) or list(scores) or list(predicted)
        names += [n for n in (*scores, *predicted) if n not in names]
        if ev.action not in names:
            names.append(ev.action)
        cands: list[dict[str, Any]] = [
            {"name": n, "score": scores.get(n), "predicted": predicted.get(n, {})} for n in names
        ]
        cands.sort(key=lambda c: (-(c["score"] if c["score"] is not None else -math.inf), c["name"]))
        self._n_decisions += 1
        entry = {
            "id": f"d{self._n_decisions}",
            "talk": ev.talk,
            "round": ev.round,
            "t": t,
            "module": ev.module,
            "proposed": ev.action,
            "action": ev.action,
            "reason": self._text(ev.reason),
            "score_meaning": score_meaning(ev.module, ev.reason),
            "elapsed_ms": finite(ev.compute_ms or ev.elapsed_ms),
            "candidates": cands,
            "operator": None,
            "feedback": None,
        }
        self.decisions.append(entry)
        talk_entry = self._talk_entry(ev.talk)
        talk_entry["decisions"] += 1
        ops: list[Op] = [("decision", entry), ("talk", talk_entry)]
        if scores:
            sums = self.policy.setdefault(ev.talk, {})
            for name, s in scores.items():
                acc = sums.setdefault(name, [0.0, 0.0])
                acc[0] += s
                acc[1] += 1
            ops.append(("policy", self._policy_payload(ev.talk)))
        return ops

    def _operator_decision(self, t: float, ev: OperatorDecision) -> list[Op]:
        info = {
            "verdict": ev.verdict,
            "autonomy": ev.autonomy,
            "operator": self._text(ev.operator),
            "waited_s": finite(ev.waited_s) or 0.0,
            "t": t,
        }
        entry = self._find_decision(
            ev.talk, ev.round, lambda e: e["operator"] is None and e["proposed"] == ev.proposed
        ) or self._find_decision(ev.talk, ev.round, lambda e: e["operator"] is None)
        ops: list[Op] = []
        if entry is not None:
            entry["operator"] = info
            entry["action"] = ev.action
            if ev.action not in {c["name"] for c in entry["candidates"]}:
                entry["candidates"].append({"name": ev.action, "score": None, "predicted": {}})
            ops.append(("decision", entry))
        talk_entry = self._talk_entry(ev.talk)
        if ev.verdict in _BY_OPERATOR:
            talk_entry["operator_decisions"] += 1
        if ev.action != ev.proposed:
            talk_entry["overrides"] += 1
        ops.append(("talk", talk_entry))
        return ops

    def _feedback(self, t: float, ev: FeedbackScored) -> list[Op]:
        reward = finite(ev.reward)
        fb = {"reward": reward, "label": ev.label, "t": t}
        entry = self._find_decision(
            ev.talk, ev.round, lambda e: e["feedback"] is None and e["action"] == ev.action
        ) or self._find_decision(ev.talk, ev.round, lambda e: e["feedback"] is None)
        ops: list[Op] = []
        by_operator = False
        if entry is not None:
            entry["feedback"] = fb
            by_operator = bool(entry["operator"] and entry["operator"]["verdict"] in _BY_OPERATOR)
            ops.append(("decision", entry))
        talk_entry = self._talk_entry(ev.talk)
        if reward is not None:
            talk_entry["reward_sum"] += reward
            rewards = talk_entry["rewards"]
            rewards.append([ev.round, reward, ev.label, ev.action, by_operator])
            if len(rewards) > self.limits.rewards_per_talk:
                del rewards[0]
        if ev.label:
            talk_entry["labels"][ev.label] = talk_entry["labels"].get(ev.label, 0) + 1
        ops.append(("talk", talk_entry))
        return ops

    def _model_adapted(self, t: float, ev: ModelAdapted) -> list[Op]:
        entry: dict[str, Any] = {
            "t": t,
            "talk": ev.talk,
            "module": ev.module,
            "strategy": ev.strategy,
            "samples": ev.samples,
            "added": ev.added,
            "base_samples": ev.base_samples,
            "compute_s": finite(ev.compute_s),
        }
        self.adaptations.append(entry)
        return [("adaptation", entry)]

    def _operator_command(self, t: float, ev: OperatorCommand) -> list[Op]:
        who = self._text(ev.operator) or "operator"
        params = dict(ev.params)
        self._commands.append({"t": t, "command": ev.command, "params": params, "operator": who})
        if ev.command == "autonomy":
            self.operator["autonomy"] = str(params.get("level", self.operator["autonomy"]))
        elif ev.command in ("pause", "resume"):
            self.operator["paused"] = ev.command == "pause"
        elif ev.command == "take_control":
            self.operator["controller"] = who
        elif ev.command == "release_control":
            self.operator["controller"] = ""
        return [("operator", self._operator_payload())]

    # ------------------------------------------------------------------ robot
    def _robot_state(self, t: float, ev: RobotStateChanged) -> list[Op]:
        old: dict[str, Any] = self.robot["state"]
        new = {k: ev.state[k] for k in _STATE_ORDER if k in ev.state}
        new.update((str(k), v) for k, v in ev.state.items() if k not in new)
        changed = [k for k, v in new.items() if old.get(k) != v] if old else []
        self.robot = {**self.robot, "state": new, "cause": ev.cause, "changed": changed, "t": t}
        return [("robot", self.robot)]

    def _robot_speech(self, t: float, ev: RobotSpeechStarted) -> list[Op]:
        self.robot = {**self.robot, "speaking": True, "text": self._text(ev.text), "question": ev.question}
        return [("robot", self.robot)]

    def _robot_speech_finished(self, t: float, ev: RobotSpeechFinished) -> list[Op]:
        self.robot = {**self.robot, "speaking": False}
        return [("robot", self.robot)]

    def _head(self, t: float, ev: HeadMoved) -> list[Op]:
        self.robot = {**self.robot, "head": {"yaw": finite(ev.yaw), "pitch": finite(ev.pitch)}}
        return [("robot", self.robot)]

    def _action(self, t: float, ev: ActionExecuted) -> list[Op]:
        if ev.name != "gesture":
            return []
        self.robot = {**self.robot, "gesture": str(ev.params.get("name", "?"))}
        return [("robot", self.robot)]

    # ------------------------------------------------------------------ user / perception
    def _gaze_sample(self, t: float, ev: GazeSample) -> list[Op]:
        if self.perceived["phase"] == "round":
            self._gaze[ev.direction] += 1
        return [self._perceived_op()]

    def _emotion_sample(self, t: float, ev: EmotionSample) -> list[Op]:
        if self.perceived["phase"] == "round":
            self._emotion[ev.emotion] += 1
        return [self._perceived_op()]

    def _face(self, t: float, ev: Event) -> list[Op]:
        return [self._perceived_op()]

    def _speech_started(self, t: float, ev: SpeechStarted) -> list[Op]:
        return [self._perceived_op()]

    def _speech_ended(self, t: float, ev: SpeechEnded) -> list[Op]:
        if self.perceived["phase"] == "round":
            self._speech_s += max(0.0, ev.duration)
        return [self._perceived_op()]

    def _question(self, t: float, ev: QuestionDetected) -> list[Op]:
        if self.perceived["phase"] == "round":
            self._questions += 1
        return [self._perceived_op()]

    # ------------------------------------------------------------------ system
    def _log(self, t: float, ev: LogMessage) -> list[Op]:
        ops: list[Op] = []
        if ev.message.startswith("session:") and not self.session["text"]:
            m = _TALKS_RE.search(ev.message)
            self.session = {
                "text": self._text(ev.message[len("session:") :].strip()),
                "talks": int(m.group(1)) if m else None,
            }
            ops.append(("session", dict(self.session)))
        if ev.level == "error":
            self.counters["errors"] += 1
            ops.append(("counters", dict(self.counters)))
        return ops

    def _error(self, t: float, ev: ErrorEvent) -> list[Op]:
        self.counters["errors"] += 1
        return [("counters", dict(self.counters))]

    def _overflow(self, t: float, ev: OverflowEvent) -> list[Op]:
        self.counters["bus_dropped"] = max(self.counters["bus_dropped"], ev.dropped)
        return [("counters", dict(self.counters))]

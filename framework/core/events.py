"""The typed event contract.

Every event on the bus is a frozen dataclass registered here under a stable ``type`` name with
a topic template. Events serialise to a JSON envelope and back::

    {"v": 1, "type": "GazeSample", "topic": "perception/sim/gaze", "t": 12.5, "seq": 41,
     "origin": "robot-1", "data": {"source": "sim", "direction": "contact"}}

``v`` is :data:`EVENT_SCHEMA_VERSION`; ``t`` is the clock time (virtual seconds in simulation,
seconds since start with a wall clock); ``seq`` is the publishing bus's sequence number. The same
envelope is used by the JSON Lines event log and by the MQTT transport, so a log can be replayed
and a remote peer sees exactly what a local subscriber sees.

Topic layout (``{source}`` is the perception source, ``sim`` for the simulated user,
``camera`` for real perception; ``{robot}`` is the robot id, ``pepper`` by default)::

    perception/{source}/face_found     FaceFound
    perception/{source}/face_lost      FaceLost
    perception/{source}/face_position  FacePosition
    perception/{source}/gaze           GazeSample
    perception/{source}/emotion        EmotionSample
    perception/{source}/speech_started SpeechStarted
    perception/{source}/speech_ended   SpeechEnded
    perception/{source}/question       QuestionDetected
    perception/{source}/silence        SilenceDetected
    robot/{robot}/speech_started       RobotSpeechStarted
    robot/{robot}/speech_finished      RobotSpeechFinished
    robot/{robot}/action               ActionExecuted
    robot/{robot}/state                RobotStateChanged
    robot/{robot}/head                 HeadMoved
    planner/activity                   ActivityStarted / ActivityFinished
    planner/step                       StepStarted
    planner/round                      RoundStarted / RoundEnded
    planner/decision                   DecisionMade
    planner/feedback                   FeedbackScored
    planner/adaptation                 ModelAdapted
    planner/log                        LogMessage
    operator/command                   OperatorCommand (the operator console, see below)
    operator/decision                  OperatorDecision
    decision/request/{client}          DecisionRequest (remote decisions, protocol 2)
    decision/reply/{client}            DecisionReply
    system/error                       ErrorEvent
    system/overflow                    OverflowEvent

Gaze directions are :data:`GAZE_DIRECTIONS`, emotions :data:`EMOTIONS`.

With the operator console attached (``hri run --console``), every decide step publishes
``DecisionMade`` (the module's proposal), then ``OperatorDecision`` (the action taken and who
settled it), then the action taken; every accepted operator command is an ``OperatorCommand``.
A log without ``OperatorDecision`` events is a run without a console: every decision autonomous.
"""

from __future__ import annotations

import dataclasses
import json
import math
import string
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar

from framework.core.registry import Registry

EVENT_SCHEMA_VERSION = 1
#: Version of the decision-service protocol (:class:`DecisionRequest` / :class:`DecisionReply`).
#: 2: each client sends on its own ``decision/request/<client>`` (1: one ``decision/request``).
DECISION_PROTOCOL = 2

EMOTIONS: tuple[str, ...] = ("angry", "disgust", "fear", "happy", "sad", "surprise", "neutral")
GAZE_DIRECTIONS: tuple[str, ...] = ("contact", "down", "up", "left", "right", "diagonal")
GAZE_STRATEGIES: tuple[str, ...] = ("human", "stare", "random")
#: Bounds of perception-event fields (checked when events are decoded: :meth:`Event.value_problem`).
MAX_FACE_ID = 2**31 - 1
MAX_EVENT_SECONDS = 86_400.0


class EventError(ValueError):
    """An envelope or payload that does not match the event contract; ``col`` is the column
    (1-based) of a JSON syntax error, where there is one."""

    def __init__(self, message: str, *, col: int | None = None) -> None:
        super().__init__(message)
        self.col = col


#: Every event type by name; third-party packages add theirs with ``@event`` in a module named by
#: an ``adaptive_hri.events`` entry point (found like every other plug-in).
EVENT_TYPES: Registry[type[Event]] = Registry("event type", "adaptive_hri.events")
_TOPIC_FIELDS: dict[type, tuple[str, ...]] = {}

E = TypeVar("E", bound="Event")


@dataclass(frozen=True, slots=True)
class Event:
    """Base class of all bus events.

    Subclasses set ``TOPIC`` (a template formatted with the event's fields) and are registered
    by :func:`event`. Fields must be JSON-serialisable (str, int, float, bool, None, lists and
    dicts of those).
    """

    TOPIC: ClassVar[str] = ""
    #: Fields that measure wall-clock time (compute times): they differ from run to run, so the
    #: event log records them only when asked to (``Message.to_dict(timings=True)``) and
    #: same-seed logs stay byte-identical.
    WALL_CLOCK: ClassVar[frozenset[str]] = frozenset()
    #: Enumerated fields: name -> the values allowed. With :attr:`RANGES`, checked whenever an
    #: event is decoded (:meth:`from_dict`: envelopes from a network, logs), so that e.g. a
    #: gaze sample with an unknown direction is dropped as a decode error, never counted.
    CHOICES: ClassVar[Mapping[str, tuple[str, ...]]] = MappingProxyType({})
    #: Number fields: name -> (lowest, highest) finite value allowed, both included.
    RANGES: ClassVar[Mapping[str, tuple[float, float]]] = MappingProxyType({})

    @property
    def topic(self) -> str:
        cls = type(self)
        names = _TOPIC_FIELDS.get(cls)
        if names is None:
            names = _TOPIC_FIELDS[cls] = tuple(f for _, f, _, _ in string.Formatter().parse(cls.TOPIC) if f)
        if not names:
            return cls.TOPIC
        return cls.TOPIC.format_map({n: getattr(self, n) for n in names})

    @classmethod
    def type_name(cls) -> str:
        return cls.__name__

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls: type[E], data: dict[str, Any]) -> E:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise EventError(f"{cls.__name__}: unknown fields {sorted(unknown)}")
        try:
            ev = cls(**data)
        except TypeError as exc:
            raise EventError(f"{cls.__name__}: {exc}") from None
        problem = ev.value_problem()
        if problem is not None:
            raise EventError(f"{cls.__name__}: {problem}")
        return ev

    def value_problem(self) -> str | None:
        """Why a field is not one of its :attr:`CHOICES` or outside its :attr:`RANGES`, or None."""
        for name, allowed in self.CHOICES.items():
            v = getattr(self, name)
            if not isinstance(v, str) or v not in allowed:
                return f"{name} must be one of {', '.join(allowed)}, not {repr(v)[:40]}"
        for name, (lo, hi) in self.RANGES.items():
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and lo <= v <= hi)
            ):
                return f"{name} must be a number in [{lo:g}, {hi:g}], not {repr(v)[:40]}"
        return None


def event(cls: type[E]) -> type[E]:
    """Class decorator: register an event type by its class name."""
    EVENT_TYPES.register(cls.__name__, cls)
    return cls


def event_types() -> dict[str, type[Event]]:
    """All registered event types by name."""
    return dict(EVENT_TYPES.items())


# --------------------------------------------------------------------------- perception
@event
@dataclass(frozen=True, slots=True)
class FaceFound(Event):
    TOPIC: ClassVar[str] = "perception/{source}/face_found"
    RANGES = MappingProxyType({"face_id": (0, MAX_FACE_ID)})
    source: str = "sim"
    face_id: int = 0


@event
@dataclass(frozen=True, slots=True)
class FaceLost(Event):
    TOPIC: ClassVar[str] = "perception/{source}/face_lost"
    RANGES = MappingProxyType({"face_id": (0, MAX_FACE_ID)})
    source: str = "sim"
    face_id: int = 0


@event
@dataclass(frozen=True, slots=True)
class FacePosition(Event):
    """Face centre in normalised image coordinates (0..1, origin top-left) and its size."""

    TOPIC: ClassVar[str] = "perception/{source}/face_position"
    RANGES = MappingProxyType(
        {
            "face_id": (0, MAX_FACE_ID),
            "x": (0.0, 1.0),
            "y": (0.0, 1.0),
            "width": (0.0, 1.0),
            "height": (0.0, 1.0),
        }
    )
    source: str = "sim"
    face_id: int = 0
    x: float = 0.5
    y: float = 0.5
    width: float = 0.0
    height: float = 0.0


@event
@dataclass(frozen=True, slots=True)
class GazeSample(Event):
    """One gaze-direction sample; ``direction`` is one of :data:`GAZE_DIRECTIONS`."""

    TOPIC: ClassVar[str] = "perception/{source}/gaze"
    CHOICES = MappingProxyType({"direction": GAZE_DIRECTIONS})
    source: str = "sim"
    direction: str = "contact"


@event
@dataclass(frozen=True, slots=True)
class EmotionSample(Event):
    """One emotion-recognition sample; ``emotion`` is one of :data:`EMOTIONS`."""

    TOPIC: ClassVar[str] = "perception/{source}/emotion"
    CHOICES = MappingProxyType({"emotion": EMOTIONS})
    RANGES = MappingProxyType({"confidence": (0.0, 1.0)})
    source: str = "sim"
    emotion: str = "neutral"
    confidence: float = 1.0


@event
@dataclass(frozen=True, slots=True)
class SpeechStarted(Event):
    TOPIC: ClassVar[str] = "perception/{source}/speech_started"
    source: str = "sim"


@event
@dataclass(frozen=True, slots=True)
class SpeechEnded(Event):
    TOPIC: ClassVar[str] = "perception/{source}/speech_ended"
    RANGES = MappingProxyType({"duration": (0.0, MAX_EVENT_SECONDS)})
    source: str = "sim"
    duration: float = 0.0
    text: str = ""


@event
@dataclass(frozen=True, slots=True)
class QuestionDetected(Event):
    TOPIC: ClassVar[str] = "perception/{source}/question"
    source: str = "sim"
    text: str = ""


@event
@dataclass(frozen=True, slots=True)
class SilenceDetected(Event):
    """The user has been silent for ``duration`` seconds: the answer is over."""

    TOPIC: ClassVar[str] = "perception/{source}/silence"
    RANGES = MappingProxyType({"duration": (0.0, MAX_EVENT_SECONDS)})
    source: str = "sim"
    duration: float = 0.0


# --------------------------------------------------------------------------- robot
@event
@dataclass(frozen=True, slots=True)
class RobotSpeechStarted(Event):
    TOPIC: ClassVar[str] = "robot/{robot}/speech_started"
    robot: str = "pepper"
    text: str = ""
    duration: float = 0.0
    question: bool = False


@event
@dataclass(frozen=True, slots=True)
class RobotSpeechFinished(Event):
    TOPIC: ClassVar[str] = "robot/{robot}/speech_finished"
    robot: str = "pepper"
    text: str = ""


@event
@dataclass(frozen=True, slots=True)
class ActionExecuted(Event):
    TOPIC: ClassVar[str] = "robot/{robot}/action"
    robot: str = "pepper"
    name: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    adaptive: bool = False


@event
@dataclass(frozen=True, slots=True)
class RobotStateChanged(Event):
    """The robot's expressive state after a change (see
    :class:`~framework.interaction.expressive_state.ExpressiveState`)."""

    TOPIC: ClassVar[str] = "robot/{robot}/state"
    robot: str = "pepper"
    state: dict[str, Any] = field(default_factory=dict)
    #: What changed it: an adaptive action name, ``gaze_strategy:<s>``, ``talk_start``, ...
    cause: str = ""


@event
@dataclass(frozen=True, slots=True)
class HeadMoved(Event):
    """The robot's head turned to (yaw, pitch) radians, e.g. to follow a face."""

    TOPIC: ClassVar[str] = "robot/{robot}/head"
    robot: str = "pepper"
    yaw: float = 0.0
    pitch: float = 0.0


# --------------------------------------------------------------------------- planner
@event
@dataclass(frozen=True, slots=True)
class ActivityStarted(Event):
    TOPIC: ClassVar[str] = "planner/activity"
    name: str = ""
    file: str = ""
    talk: int = 0


@event
@dataclass(frozen=True, slots=True)
class ActivityFinished(Event):
    TOPIC: ClassVar[str] = "planner/activity"
    name: str = ""
    talk: int = 0
    status: str = "completed"  # completed | failed | cancelled


@event
@dataclass(frozen=True, slots=True)
class StepStarted(Event):
    TOPIC: ClassVar[str] = "planner/step"
    kind: str = ""
    line: int = 0
    detail: str = ""


@event
@dataclass(frozen=True, slots=True)
class RoundStarted(Event):
    TOPIC: ClassVar[str] = "planner/round"
    talk: int = 0
    round: int = 0


@event
@dataclass(frozen=True, slots=True)
class RoundEnded(Event):
    """A round (robot asks, user answers) is over; ``observation`` is the round's perception
    summary (see :class:`framework.interaction.observation.RoundObservation`)."""

    TOPIC: ClassVar[str] = "planner/round"
    talk: int = 0
    round: int = 0
    observation: dict[str, Any] = field(default_factory=dict)
    #: The user was not silent before the ask step's ``timeout``: ``observation`` is what was
    #: seen until then.
    timed_out: bool = False


@event
@dataclass(frozen=True, slots=True)
class DecisionMade(Event):
    """The decision module chose ``action`` among ``candidates``; ``scores`` holds the predicted
    quality per candidate and ``predicted`` the predicted reaction (label -> probability) per
    candidate. ``elapsed_ms`` is clock time (0 on the virtual clock), ``compute_ms`` the wall-clock
    time the module computed (recorded in logs only with timings, see :attr:`Event.WALL_CLOCK`)."""

    TOPIC: ClassVar[str] = "planner/decision"
    WALL_CLOCK: ClassVar[frozenset[str]] = frozenset({"compute_ms"})
    talk: int = 0
    round: int = 0
    module: str = ""
    action: str = ""
    scores: dict[str, float] = field(default_factory=dict)
    predicted: dict[str, dict[str, float]] = field(default_factory=dict)
    reason: str = ""
    elapsed_ms: float = 0.0
    candidates: list[str] = field(default_factory=list)
    compute_ms: float = 0.0


@event
@dataclass(frozen=True, slots=True)
class FeedbackScored(Event):
    """Feedback on a decision: the reward of Eq. 1 and, in simulation, the expert-system label."""

    TOPIC: ClassVar[str] = "planner/feedback"
    talk: int = 0
    round: int = 0
    action: str = ""
    reward: float = 0.0
    label: str | None = None


@event
@dataclass(frozen=True, slots=True)
class ModelAdapted(Event):
    """A learning decision module adapted its user model to the person after ``talk``.

    ``samples`` is how many of this person's samples the new model was trained on (``added`` of
    them from this talk), ``base_samples`` the bootstrapped base rows mixed in, ``strategy`` how
    (:mod:`framework.learning.adaptation`), ``compute_s`` the wall seconds it took (recorded in
    logs only with timings)."""

    TOPIC: ClassVar[str] = "planner/adaptation"
    WALL_CLOCK: ClassVar[frozenset[str]] = frozenset({"compute_s"})
    talk: int = 0
    module: str = ""
    strategy: str = ""
    samples: int = 0
    added: int = 0
    base_samples: int = 0
    compute_s: float = 0.0


@event
@dataclass(frozen=True, slots=True)
class LogMessage(Event):
    TOPIC: ClassVar[str] = "planner/log"
    level: str = "info"
    message: str = ""


# --------------------------------------------------------------------------- operator console
#: The commands an :class:`OperatorCommand` records.
OPERATOR_COMMANDS: tuple[str, ...] = (
    "pause",
    "resume",
    "autonomy",
    "say",
    "action",
    "stop",
    "take_control",
    "release_control",
)
#: How a decision proposal was settled (:attr:`OperatorDecision.verdict`).
OPERATOR_VERDICTS: tuple[str, ...] = ("auto", "approved", "replaced", "chosen", "timeout")


@event
@dataclass(frozen=True, slots=True)
class OperatorCommand(Event):
    """A command of the operator console, recorded when the console accepted it (validated).

    ``command`` is one of :data:`OPERATOR_COMMANDS`; ``params``: ``autonomy`` ``{"level":
    "auto"|"confirm"|"manual", "deadline_s": s}``, ``say`` ``{"text": ...}``, ``action``
    ``{"name": ..., "params": {...}}`` (checked against the action's JSON Schema),
    ``take_control`` ``{"force": bool}``, ``release_control`` ``{"reason": ...}`` when the
    browser went away, the others ``{}``. ``operator`` names the browser (``"alice#3"``: the
    name typed on the page and the browser's number, or ``"#3"``)."""

    TOPIC: ClassVar[str] = "operator/command"
    command: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    operator: str = ""


@event
@dataclass(frozen=True, slots=True)
class OperatorDecision(Event):
    """How the decision module's proposal at a decide step was settled (console attached).

    ``proposed`` is the module's choice (``DecisionMade.action``), ``action`` the one executed.
    ``verdict`` (:data:`OPERATOR_VERDICTS`): ``auto`` (autonomy ``auto``, or a watch-only
    console), ``approved`` / ``replaced`` (``confirm``: the operator kept or replaced it),
    ``chosen`` (``manual``: the operator picked ``action``), ``timeout`` (no answer before the
    deadline: the proposal stands). ``waited_s`` is the wall time the decision waited for the
    operator (0 for ``auto``, so a watch-only console keeps same-seed logs alike apart from
    these events)."""

    TOPIC: ClassVar[str] = "operator/decision"
    talk: int = 0
    round: int = 0
    proposed: str = ""
    action: str = ""
    verdict: str = "auto"
    autonomy: str = "auto"
    operator: str = ""
    waited_s: float = 0.0


# --------------------------------------------------------------------------- decision service
@event
@dataclass(frozen=True, slots=True)
class DecisionRequest(Event):
    """A request to the decision service, on the sending client's own topic (protocol 2).

    The client id is a topic level, so a broker ACL can let each client publish only on its
    own ``decision/request/<client>`` (see :mod:`framework.decision.service`)."""

    TOPIC: ClassVar[str] = "decision/request/{client}"
    request_id: str = ""
    client: str = ""
    context: dict[str, Any] = field(default_factory=dict)
    #: ``decide`` (``context`` is a DecisionContext), ``feedback`` (a Feedback) or ``end_talk``
    #: (``{"talk": n}``); see :mod:`framework.decision.service`.
    kind: str = "decide"
    #: A random id of the sending run: two runs claiming one client id are told apart by it.
    run: str = ""
    #: :data:`DECISION_PROTOCOL` of the sender (protocol 1 had one shared ``decision/request``).
    protocol: int = DECISION_PROTOCOL


@event
@dataclass(frozen=True, slots=True)
class DecisionReply(Event):
    TOPIC: ClassVar[str] = "decision/reply/{client}"
    request_id: str = ""
    client: str = ""
    decision: dict[str, Any] = field(default_factory=dict)
    error: str | None = None


# --------------------------------------------------------------------------- system
@event
@dataclass(frozen=True, slots=True)
class ErrorEvent(Event):
    """Something failed (e.g. a subscriber raised); the bus and other subscribers go on."""

    TOPIC: ClassVar[str] = "system/error"
    source: str = ""
    message: str = ""
    topic_of_event: str = ""


@event
@dataclass(frozen=True, slots=True)
class OverflowEvent(Event):
    """A subscriber's queue was full and ``dropped`` events were discarded so far."""

    TOPIC: ClassVar[str] = "system/overflow"
    subscriber: str = ""
    dropped: int = 0
    policy: str = ""


# --------------------------------------------------------------------------- envelope
@dataclass(frozen=True, slots=True)
class Message:
    """An event as delivered: its topic, clock time, sequence number and origin."""

    topic: str
    event: Event
    time: float
    seq: int
    origin: str = ""

    def to_dict(self, *, timings: bool = False) -> dict[str, Any]:
        """The JSON envelope: the same for the same run, byte for byte; the event's wall-clock
        fields (:attr:`Event.WALL_CLOCK`) only with ``timings``."""
        data = self.event.to_dict()
        if not timings:
            for name in self.event.WALL_CLOCK:
                data.pop(name, None)
        return {
            "v": EVENT_SCHEMA_VERSION,
            "type": self.event.type_name(),
            "topic": self.topic,
            "t": round(self.time, 6),
            "seq": self.seq,
            "origin": self.origin,
            "data": data,
        }

    def to_json(self, *, timings: bool = False, strict: bool = False) -> str:
        """The envelope as one line; ``strict``: raise ValueError on a NaN or infinite number
        (Python writes them as the non-JSON tokens NaN and Infinity otherwise)."""
        return json.dumps(
            self.to_dict(timings=timings), separators=(",", ":"), sort_keys=True, allow_nan=not strict
        )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Message:
        if not isinstance(d, dict):
            raise EventError("envelope must be a JSON object")
        version = d.get("v")
        if version != EVENT_SCHEMA_VERSION:
            raise EventError(
                f"event schema version {version!r} is not supported (expected {EVENT_SCHEMA_VERSION})"
            )
        type_name = d.get("type")
        event_cls = EVENT_TYPES.find(type_name) if isinstance(type_name, str) else None
        if event_cls is None:
            raise EventError(f"unknown event type {str(type_name)[:80]!r}")
        data = d.get("data")
        if not isinstance(data, dict):
            raise EventError("envelope field 'data' must be an object")
        ev = event_cls.from_dict(data)
        try:
            return cls(
                topic=str(d.get("topic") or ev.topic),
                event=ev,
                time=float(d.get("t", 0.0)),
                seq=int(d.get("seq", 0)),
                origin=str(d.get("origin", "")),
            )
        except (TypeError, ValueError) as exc:
            raise EventError(f"bad envelope: {exc}") from None

    @classmethod
    def from_json(cls, text: str | bytes, limits: JsonLimits | None = None) -> Message:
        """Parse an envelope; with ``limits`` (what arrives from a network), an oversized or
        too deeply nested payload is refused before it is used (see :class:`JsonLimits`)."""
        if limits is not None and len(text) > limits.max_bytes:
            raise EventError(f"payload of {len(text)} bytes is over the limit of {limits.max_bytes}")
        try:
            d = json.loads(text)
        except RecursionError:
            raise EventError("not JSON: nested too deeply") from None
        except json.JSONDecodeError as exc:
            raise EventError(f"not JSON ({exc.msg})", col=exc.colno) from None
        except (ValueError, UnicodeDecodeError) as exc:  # the int digit limit, bytes that are not UTF-8
            raise EventError(f"not JSON: {exc}") from None
        if limits is not None:
            problem = json_shape_problem(d, limits)
            if problem is not None:
                raise EventError(problem)
        return cls.from_dict(d)


@dataclass(frozen=True, slots=True)
class JsonLimits:
    """Bounds on a JSON document from an untrusted peer (checked by :meth:`Message.from_json`).

    ``max_bytes`` is checked before parsing; the parser itself refuses nesting deeper than
    Python's recursion limit, and :func:`json_shape_problem` then bounds the depth (containers
    inside containers) and the number of values without recursing.
    """

    max_bytes: int = 256 * 1024
    max_depth: int = 32
    max_items: int = 20_000


def json_shape_problem(value: Any, limits: JsonLimits) -> str | None:
    """Why parsed JSON ``value`` is too deep or too large for ``limits``, or ``None``."""
    stack: list[tuple[Any, int]] = [(value, 1)]
    items = 0
    while stack:
        v, depth = stack.pop()
        items += 1
        if items > limits.max_items:
            return f"more than {limits.max_items} values"
        if isinstance(v, dict):
            children: Any = v.values()
        elif isinstance(v, list):
            children = v
        else:
            continue
        if depth > limits.max_depth:
            return f"nested deeper than {limits.max_depth} levels"
        stack.extend((c, depth + 1) for c in children)
    return None

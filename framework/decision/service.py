"""The adaptive decision module as a service (the paper's server).

``hri serve decision --broker URL --model FILE`` runs a :class:`DecisionService` on a bus with
the MQTT transport. Robots (``hri run ... --broker URL --decision remote``, i.e.
:class:`framework.decision.remote.RemoteDecision`) talk to it only through the broker.

Protocol 2 (:data:`~framework.core.events.DECISION_PROTOCOL`; topics under the transport's
prefix, JSON envelopes as everywhere):

* ``decision/request/{client}`` - :class:`~framework.core.events.DecisionRequest` with
  ``request_id``, ``client`` (equal to the topic's last level), ``kind``, ``run`` (a random id
  of the sending run) and ``protocol``:

  - ``decide``: ``context`` is a :class:`~framework.decision.module.DecisionContext` (``to_dict``);
  - ``feedback``: ``context`` is :func:`encode_feedback` of a :class:`~framework.decision.module.Feedback`
    (the paper's ``apply_user_feedback``);
  - ``end_talk``: ``context`` is ``{"talk": n}`` (where learning modules adapt);

* ``decision/reply/{client}`` - :class:`~framework.core.events.DecisionReply` with the same
  ``request_id``: the :class:`~framework.decision.module.Decision` (``to_dict`` plus ``elapsed_ms``)
  for ``decide``, ``{}`` as the acknowledgement of ``feedback`` / ``end_talk``, or ``error``.

  Protocol 1 sent every request on one ``decision/request`` topic; a protocol-1 robot gets no
  answer from this service (it falls back locally).

Validation
    Every request is checked against the schema before any field is used
    (:func:`request_problem`): the client id must be a safe topic level
    (:func:`framework.core.topics.segment_problem`) equal to the request topic's last level, the
    request id a short printable string, the kind and protocol known, the context an object of
    bounded depth and size whose numbers are finite and bounded (:class:`ServiceLimits`), and a
    decide / feedback context field by field (:func:`context_problem`, :func:`feedback_problem`:
    observation shares in [0, 1], counts non-negative integers, robot-state values in their
    enumerations, known action names, a finite reward, a known label, no unknown field). A
    request that fails is refused: counted (``refused``), logged in one line (the first ten,
    then every power of two), and answered with an error only when its client id and request
    id are valid. A request whose client id is on a topic of another client is refused, so with
    a broker ACL that lets each client publish only on ``decision/request/<its client id>`` the
    broker, not the payload, says who is asking (docs/security.md).

Exactly-once application
    A client retries a request with the *same* id until it has a reply. The service remembers
    the last ``cache_size`` replies of each client: a retry of an answered request is answered
    again from that cache and never reaches the decision module a second time; a retry of a
    request still being worked on is ignored (its reply is on its way). This holds for
    feedback and end-of-talk requests too, so an adaptation step is never applied twice.

Several robots, fairly
    Each client id gets its own decision module instance (its own user-model state, created on
    its first request), its own bounded queue (``client_queue``) and its own worker, which
    handles that client's requests strictly in arrival order and lets the other workers run
    after every request: a client flooding the service fills only its own queue (the excess is
    dropped and counted) and delays another client's request by at most one of its own. An
    optional per-client rate limit (``client_rate`` requests/s, bursts of ``client_burst``)
    bounds what a client may cost at all.

Bounded state
    At most ``max_clients`` clients are kept; a client idle for ``client_idle_s`` seconds is
    forgotten (its module is shut down), and a new client beyond the cap replaces the least
    recently active idle one (or is refused when every client is busy). Without adaptation the
    model is shared by all clients; with ``adapt`` every client has its own copy.

Deadlines, and a responsive service
    A module's ``decide`` runs off the event loop, in a thread of its client (under a wall
    clock; inline under a virtual clock, where time only moves when the loop waits), so a slow
    or stuck model never freezes the other clients, the intake or the signal handlers (SIGINT
    and SIGTERM stop the service at once). A decision that takes longer than
    ``decision_deadline_s`` (2 s by default, the robots' own deadline) is answered with an error
    (the robot falls back locally) and counted (``timeouts``). One client's module is never
    called twice at once: until a late decision has returned, that client's further requests
    are answered with an error; the thread is a daemon, so a decision that never returns does
    not keep the process alive either.

One run per client id
    A client id belongs to the run (``run``) that first used it until it has been idle for
    ``client_idle_s``: requests from another run with the same client id are refused with an
    error (``collisions``), never merged into the first run's user model.
"""

from __future__ import annotations

import asyncio
import contextlib
import copy
import dataclasses
import logging
import math
import threading
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.core.bus import EventBus, Subscription
from framework.core.errors import ConfigError, HriError
from framework.core.events import (
    DECISION_PROTOCOL,
    EMOTIONS,
    GAZE_DIRECTIONS,
    GAZE_STRATEGIES,
    DecisionReply,
    DecisionRequest,
    JsonLimits,
    LogMessage,
    Message,
    json_shape_problem,
)
from framework.core.topics import segment_problem
from framework.decision.module import (
    DECISION_MODULES,
    Decision,
    DecisionContext,
    DecisionModule,
    Feedback,
    decide_now,
)
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, GESTURE_STYLES, LEVELS
from framework.interaction.features import LABELS
from framework.interaction.observation import TRIGGERED_EVENTS, RoundObservation

if TYPE_CHECKING:
    from framework.learning.user_models import UserModel

log = logging.getLogger("adaptive_hri.decision_service")

#: The pattern the service subscribes to: every client's own request topic.
REQUEST_PATTERN = "decision/request/+"
#: Protocol 1's one request topic (kept as a name for messages; the service does not serve it).
REQUEST_TOPIC = "decision/request"
REQUEST_KINDS = ("decide", "feedback", "end_talk")
MAX_REQUEST_ID_CHARS = 128


class DecisionTimeout(HriError):
    """A decision that did not come within the service's deadline."""


def request_topic(client: str) -> str:
    return f"{REQUEST_TOPIC}/{client}"


def reply_topic(client: str) -> str:
    return f"decision/reply/{client}"


def encode_feedback(fb: Feedback) -> dict[str, Any]:
    """A :class:`Feedback` as JSON-ready data (the ``context`` of a ``feedback`` request)."""
    return {
        "context": fb.context.to_dict(),
        "action": fb.action,
        "after": fb.after.to_dict(),
        "reward": float(fb.reward),
        "label": fb.label,
    }


def decode_feedback(data: dict[str, Any]) -> Feedback:
    label = data.get("label")
    return Feedback(
        context=DecisionContext.from_dict(data["context"]),
        action=str(data["action"]),
        after=RoundObservation.from_dict(data["after"]),
        reward=float(data["reward"]),
        label=None if label is None else str(label),
    )


@dataclass(frozen=True)
class ServiceLimits:
    """The service's bounds (documented in docs/security.md; CLI options of ``hri serve decision``).

    ``max_clients`` clients at once, each forgotten after ``client_idle_s`` idle seconds;
    ``client_queue`` requests waiting per client; ``decision_deadline_s`` wall seconds a decision
    may take before it is answered with an error; ``client_rate`` requests/s per client with
    bursts of ``client_burst`` (0: no rate limit); ``cache_size`` replies remembered per
    client for retries; ``context``: the depth and size of a request's context; numbers in it
    must be finite and at most ``max_number`` in magnitude.
    """

    max_clients: int = 100
    client_idle_s: float = 600.0
    client_queue: int = 16
    client_rate: float = 0.0
    client_burst: int = 50
    cache_size: int = 32
    context: JsonLimits = JsonLimits(max_bytes=64 * 1024, max_depth=8, max_items=4000)
    max_number: float = 1e12
    decision_deadline_s: float = 2.0

    def check(self) -> None:
        for name in ("max_clients", "client_queue", "client_burst", "cache_size"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"decision service: {name} must be at least 1")
        if not self.client_idle_s > 0:
            raise ConfigError("decision service: client_idle_s must be positive")
        if not self.client_rate >= 0:
            raise ConfigError("decision service: client_rate must be 0 (no limit) or positive")
        if not self.decision_deadline_s > 0:
            raise ConfigError("decision service: decision_deadline_s must be positive")


def _short(value: object, n: int = 60) -> str:
    """``repr`` of an untrusted value, cut to ``n`` characters (for one-line log messages)."""
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _numbers_problem(value: Any, bound: float) -> str | None:
    """Why a JSON value holds a number that is not finite or over ``bound``, or ``None``."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, bool) or v is None or isinstance(v, str):
            continue
        elif isinstance(v, int):
            if abs(v) > bound:
                return f"a number over {bound:g} in magnitude"
        elif isinstance(v, float):
            if not math.isfinite(v) or abs(v) > bound:
                return f"a number that is not finite or over {bound:g} in magnitude"
        else:
            return f"a value of type {type(v).__name__}"
    return None


def request_problem(message: Message, limits: ServiceLimits) -> str | None:
    """Why ``message`` is not a valid protocol-2 decision request, or ``None``.

    Checks the topic, every envelope field's type and bounds, and the context's shape before
    anything else reads them (see the module docs, *Validation*).
    """
    ev = message.event
    if not isinstance(ev, DecisionRequest):
        return f"a {type(ev).__name__} event on the request topic"
    problem = segment_problem(ev.client)
    if problem is not None:
        return f"client id {problem}"
    if message.topic != request_topic(ev.client):
        return "the client id is not the one of the request topic"
    rid = ev.request_id
    if not isinstance(rid, str):
        return f"request id must be a string, not {type(rid).__name__}"
    if not rid or len(rid) > MAX_REQUEST_ID_CHARS or not rid.isprintable():
        return f"request id must be 1..{MAX_REQUEST_ID_CHARS} printable characters"
    if not isinstance(ev.run, str) or len(ev.run) > MAX_REQUEST_ID_CHARS:
        return f"run must be a string of at most {MAX_REQUEST_ID_CHARS} characters"
    if isinstance(ev.protocol, bool) or ev.protocol != DECISION_PROTOCOL:
        return f"decision protocol {_short(ev.protocol)} is not supported (this service: {DECISION_PROTOCOL})"
    if not isinstance(ev.kind, str) or ev.kind not in REQUEST_KINDS:
        return f"unknown request kind {_short(ev.kind)} (expected {', '.join(REQUEST_KINDS)})"
    ctx = ev.context
    if not isinstance(ctx, dict):
        return f"context must be an object, not {type(ctx).__name__}"
    problem = json_shape_problem(ctx, limits.context) or _numbers_problem(ctx, limits.max_number)
    if problem is not None:
        return f"context: {problem}"
    if ev.kind == "end_talk":
        talk = ctx.get("talk", 0)
        if isinstance(talk, bool) or not isinstance(talk, int) or talk < 0:
            return "end_talk: 'talk' must be a non-negative integer"
    else:
        problem = context_problem(ctx) if ev.kind == "decide" else feedback_problem(ctx)
        if problem is not None:
            return f"{ev.kind}: {problem}"
    return None


# The schema of a decide / feedback context (what DecisionContext.from_dict and decode_feedback
# read), checked field by field so that a bad value is refused in one line naming the field.
_SHARE_FIELDS = ("time_from_last_question", "time_from_last_event", "user_speech_time")
_COUNT_FIELDS = ("number_of_question_asked", "silence_detected")
_OBSERVATION_FIELDS = frozenset(f.name for f in dataclasses.fields(RoundObservation))
_STATE_CHOICES: dict[str, tuple[str, ...]] = {
    "volume": LEVELS,
    "speech_rate": LEVELS,
    "pitch": LEVELS,
    "gesture_style": GESTURE_STYLES,
    "gaze_strategy": GAZE_STRATEGIES,
}
_STATE_FLAGS = ("movements", "gaze")
_CONTEXT_FIELDS = frozenset(
    {"observation", "robot_state", "candidates", "talk", "round", "person", "rounds_left"}
)
_FEEDBACK_FIELDS = frozenset({"context", "action", "after", "reward", "label"})


def _is_share(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and 0 <= v <= 1


def _is_count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _unknown(d: dict[str, Any], known: frozenset[str], where: str) -> str | None:
    extra = sorted(str(k) for k in set(d) - known)
    return f"{where} has an unknown field {_short(extra[0], 40)}" if extra else None


def observation_problem(d: Any, where: str) -> str | None:
    """Why ``d`` is not a :meth:`RoundObservation.to_dict` (shares in [0, 1], counts >= 0)."""
    if not isinstance(d, dict):
        return f"'{where}' must be an object, not {type(d).__name__}"
    problem = _unknown(d, _OBSERVATION_FIELDS, f"'{where}'")
    if problem is not None:
        return problem
    for key in _SHARE_FIELDS:
        if key in d and not _is_share(d[key]):
            return f"'{where}.{key}' must be a number in [0, 1], not {_short(d[key], 40)}"
    for key in _COUNT_FIELDS:
        if key in d and not _is_count(d[key]):
            return f"'{where}.{key}' must be a non-negative integer, not {_short(d[key], 40)}"
    groups = (
        ("emotions", EMOTIONS, _is_share, "a share in [0, 1]"),
        ("gaze", GAZE_DIRECTIONS, _is_share, "a share in [0, 1]"),
        ("triggered", TRIGGERED_EVENTS, _is_count, "a non-negative integer"),
    )
    for key, names, ok, what in groups:
        if key not in d:
            continue
        group = d[key]
        if not isinstance(group, dict):
            return f"'{where}.{key}' must be an object, not {type(group).__name__}"
        for name, v in group.items():
            if name not in names:
                return f"'{where}.{key}' has an unknown key {_short(name, 40)} (expected {', '.join(names)})"
            if not ok(v):
                return f"'{where}.{key}.{name}' must be {what}, not {_short(v, 40)}"
    return None


def robot_state_problem(d: Any, where: str) -> str | None:
    """Why ``d`` is not an :meth:`ExpressiveState.to_dict` (every value in its enumeration)."""
    if not isinstance(d, dict):
        return f"'{where}' must be an object, not {type(d).__name__}"
    problem = _unknown(d, frozenset((*_STATE_CHOICES, *_STATE_FLAGS)), f"'{where}'")
    if problem is not None:
        return problem
    for key, allowed in _STATE_CHOICES.items():
        if key in d and (not isinstance(d[key], str) or d[key] not in allowed):
            return f"'{where}.{key}' must be one of {', '.join(allowed)}, not {_short(d[key], 40)}"
    for key in _STATE_FLAGS:
        if key in d and not isinstance(d[key], bool):
            return f"'{where}.{key}' must be true or false, not {_short(d[key], 40)}"
    return None


def context_problem(d: Any, where: str = "") -> str | None:
    """Why ``d`` is not a :meth:`DecisionContext.to_dict` (see :func:`request_problem`)."""
    name = (lambda key: f"{where}.{key}") if where else (lambda key: key)
    if not isinstance(d, dict):
        return f"'{where or 'context'}' must be an object, not {type(d).__name__}"
    problem = _unknown(d, _CONTEXT_FIELDS, f"'{where or 'context'}'")
    for key in ("observation", "robot_state"):
        if problem is None and key not in d:
            problem = f"'{name(key)}' is missing"
    problem = (
        problem
        or observation_problem(d["observation"], name("observation"))
        or robot_state_problem(d["robot_state"], name("robot_state"))
    )
    if problem is not None:
        return problem
    candidates = d.get("candidates", ADAPTIVE_ACTIONS)
    if (
        not isinstance(candidates, list | tuple)
        or not candidates
        or any(not isinstance(c, str) or c not in ADAPTIVE_ACTIONS for c in candidates)
    ):
        return f"'{name('candidates')}' must be a non-empty list of adaptive action names"
    for key in ("talk", "round"):
        if key in d and not _is_count(d[key]):
            return f"'{name(key)}' must be a non-negative integer, not {_short(d[key], 40)}"
    if d.get("rounds_left") is not None and not _is_count(d["rounds_left"]):
        return f"'{name('rounds_left')}' must be a non-negative integer or null"
    if "person" in d and (not isinstance(d["person"], str) or len(d["person"]) > MAX_REQUEST_ID_CHARS):
        return f"'{name('person')}' must be a string of at most {MAX_REQUEST_ID_CHARS} characters"
    return None


def feedback_problem(d: dict[str, Any]) -> str | None:
    """Why ``d`` is not an :func:`encode_feedback` (see :func:`request_problem`)."""
    problem = _unknown(d, _FEEDBACK_FIELDS, "the feedback")
    for key in sorted(_FEEDBACK_FIELDS - {"label"}):
        if problem is None and key not in d:
            problem = f"'{key}' is missing"
    problem = problem or context_problem(d["context"], "context") or observation_problem(d["after"], "after")
    if problem is not None:
        return problem
    if not isinstance(d["action"], str) or d["action"] not in ADAPTIVE_ACTIONS:
        return f"'action' must be an adaptive action name, not {_short(d['action'], 40)}"
    reward = d["reward"]
    if isinstance(reward, bool) or not isinstance(reward, int | float) or not math.isfinite(reward):
        return f"'reward' must be a finite number, not {_short(reward, 40)}"
    if d.get("label") is not None and d["label"] not in LABELS:
        return f"'label' must be one of {', '.join(LABELS)} or null, not {_short(d['label'], 40)}"
    return None


@dataclass
class ServiceStats:
    """What the service did; printed as JSON when it stops."""

    requests: int = 0  # request messages received (including retries and refused ones)
    decided: int = 0  # decide requests applied (the decision module ran)
    feedback: int = 0  # feedback requests applied
    end_talks: int = 0  # end-of-talk requests applied
    duplicates: int = 0  # retries answered from the reply cache (not applied again)
    duplicates_in_progress: int = 0  # retries of a request still being worked on (ignored)
    errors: int = 0  # requests answered with an error
    timeouts: int = 0  # decisions answered with an error after decision_deadline_s
    refused: int = 0  # requests that failed validation (see request_problem)
    overloaded: int = 0  # requests dropped because their client's queue was full
    rate_limited: int = 0  # requests dropped by the per-client rate limit
    collisions: int = 0  # requests of another run on a client id in use (refused)
    unreachable_clients: int = 0  # clients that never seem to receive their replies (an ACL?)
    clients_created: int = 0
    clients_expired: int = 0  # forgotten after client_idle_s
    clients_evicted: int = 0  # replaced by a new client at max_clients
    clients_refused: int = 0  # new clients refused at max_clients (every client busy)
    clients: list[str] = field(default_factory=list)  # the clients kept now
    per_client: dict[str, dict[str, int]] = field(default_factory=dict)


class _Client:
    def __init__(
        self, name: str, run: str, module: DecisionModule, limits: ServiceLimits, now: float
    ) -> None:
        self.name = name
        self.run = run
        self.module = module
        self.queue: asyncio.Queue[DecisionRequest] = asyncio.Queue(maxsize=limits.client_queue)
        self.cache: OrderedDict[str, DecisionReply] = OrderedDict()
        self.pending: set[str] = set()
        self.task: asyncio.Task[None] | None = None
        self.deciding = False  # a decision is running off the loop (set by its thread when it ends)
        self.ready = False
        self.busy = False
        self.last = now  # time of the last request (the service's clock)
        self.tokens = float(limits.client_burst)
        self.refill = now
        self.overload_reply = -math.inf
        self.retries_after_reply = 0
        self.counts = {
            "decided": 0,
            "feedback": 0,
            "end_talks": 0,
            "duplicates": 0,
            "errors": 0,
            "dropped": 0,
            "timeouts": 0,
        }

    @property
    def idle(self) -> bool:
        return not self.busy and self.queue.empty() and not self.deciding


class DecisionService:
    """Answers :class:`DecisionRequest` messages on ``bus`` (see the module docs).

    ``module`` names a registered decision module (``mpc`` by default); each client gets its own,
    built by the registry from ``options`` (plus ``horizon`` and ``model`` when given) with the
    service's ``seed`` and clock, and ``provided`` (e.g. a default-model provider) for the
    options the module declares. ``model`` is a model file: it is loaded once with
    :func:`framework.learning.user_models.load_model` when the service starts (so a bad file
    fails at start; ``trust`` also loads a pickled file: it can run arbitrary code, only for files
    you made); clients share it, or each gets its own copy when the module adapts
    (option ``adapt``). ``limits`` bounds clients, queues, rates and requests
    (:class:`ServiceLimits`); ``cache_size``, when given, overrides ``limits.cache_size``.
    """

    def __init__(
        self,
        bus: EventBus,
        *,
        module: str = "mpc",
        model: str | Path | None = None,
        trust: bool = False,
        horizon: int | None = None,
        seed: int = 0,
        options: dict[str, Any] | None = None,
        cache_size: int | None = None,
        provided: dict[str, Any] | None = None,
        limits: ServiceLimits | None = None,
    ) -> None:
        limits = limits or ServiceLimits()
        if cache_size is not None:
            limits = replace(limits, cache_size=cache_size)
        limits.check()
        self.bus = bus
        self.module_name = module
        self.model_path = Path(model) if model is not None else None
        self.trust = trust
        self.horizon = horizon
        self.seed = seed
        self.options = dict(options or {})
        self.provided = dict(provided or {})
        self.limits = limits
        self.cache_size = limits.cache_size
        self.stats = ServiceStats()
        self._model: UserModel | None = None
        self._clients: OrderedDict[str, _Client] = OrderedDict()  # least recently active first
        self._sub: Subscription | None = None
        self._sweeper: asyncio.Task[None] | None = None
        self._logged: dict[str, int] = {}

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Resolve the module, load the model, subscribe to requests."""
        factory = DECISION_MODULES.get(self.module_name)
        if self.model_path is not None:
            if "model" not in getattr(factory, "defaults", {}):
                raise ConfigError(f"decision module {self.module_name!r} takes no model")
            if not self.model_path.is_file():
                raise ConfigError(f"model file {self.model_path} does not exist")
            # heavy: sklearn, lightgbm; only with a model file
            from framework.learning.user_models import load_model

            path = self.model_path
            loaded = await self.bus.clock.run_blocking(lambda: load_model(path, trust=self.trust))
            self._model = loaded.model
        # Build the first module now: a bad option fails at start, not at the first request.
        self._make_module("<check>")
        self._sub = self.bus.on(REQUEST_PATTERN, self._on_request, name="decision-service", maxsize=10_000)
        self._sweeper = asyncio.get_running_loop().create_task(self._sweep(), name="decision-service-sweep")

    async def stop(self) -> None:
        if self._sub is not None:
            self._sub.close()
            self._sub = None
        if self._sweeper is not None:
            self._sweeper.cancel()
            await asyncio.gather(self._sweeper, return_exceptions=True)
            self._sweeper = None
        clients = list(self._clients.values())
        for c in clients:
            if c.task is not None:
                c.task.cancel()
        await asyncio.gather(*(c.task for c in clients if c.task is not None), return_exceptions=True)
        for c in clients:
            await self._shutdown_module(c)

    def summary(self) -> dict[str, Any]:
        s = self.stats
        s.clients = sorted(self._clients)
        s.per_client = {n: dict(c.counts) for n, c in sorted(self._clients.items())}
        return asdict(s)

    # ------------------------------------------------------------------ clients
    def _make_module(self, client: str) -> DecisionModule:
        """A client's own module, built through the registry (the service's options, its model)."""
        options = dict(self.options)
        if self.horizon is not None:
            options["horizon"] = self.horizon
        if self._model is not None:
            # An adapting module changes its model: it gets its own copy; otherwise one is shared.
            options["model"] = copy.deepcopy(self._model) if options.get("adapt") else self._model
        provided = {"seed": self.seed, "clock": self.bus.clock, **self.provided}
        module: DecisionModule = DECISION_MODULES.build(self.module_name, options, provided=provided)
        return module

    async def _shutdown_module(self, c: _Client) -> None:
        if c.ready:
            c.ready = False
            try:
                await c.module.shutdown()
            except Exception as exc:  # noqa: BLE001 - shutting down anyway
                log.warning("shutting down the module of %s failed: %s", c.name, exc)

    def _forget(self, c: _Client, why: str) -> None:
        """Drop a client's state (its module is shut down in the background)."""
        self._clients.pop(c.name, None)
        if c.task is not None:
            c.task.cancel()
        log.info("forgot client %s (%s; %d clients)", c.name, why, len(self._clients))
        loop = asyncio.get_running_loop()
        loop.create_task(self._shutdown_module(c), name=f"decision-client-shutdown:{c.name}")

    def _client(self, name: str, run: str, now: float) -> _Client | None:
        """The client ``name`` (created on its first request), or None when it cannot be had."""
        c = self._clients.get(name)
        if c is not None:
            self._clients.move_to_end(name)
            return c
        if len(self._clients) >= self.limits.max_clients:
            victim = next((v for v in self._clients.values() if v.idle), None)
            if victim is None:
                self.stats.clients_refused += 1
                return None
            self.stats.clients_evicted += 1
            self._forget(victim, f"replaced by a new client at the limit of {self.limits.max_clients}")
        c = _Client(name, run, self._make_module(name), self.limits, now)
        self._clients[name] = c
        self.stats.clients_created += 1
        c.task = asyncio.get_running_loop().create_task(self._worker(c), name=f"decision-client:{name}")
        log.info("new client %s (%d clients)", name, len(self._clients))
        self.bus.publish_nowait(LogMessage(message=f"decision service: new client {name}"))
        return c

    async def _sweep(self) -> None:
        """Forget clients idle for ``client_idle_s``."""
        idle_s = self.limits.client_idle_s
        period = min(max(idle_s / 4, 0.05), 60.0)
        clock = self.bus.clock
        while True:
            await clock.sleep(period)
            now = clock.now()
            for c in [c for c in self._clients.values() if c.idle and now - c.last >= idle_s]:
                self.stats.clients_expired += 1
                self._forget(c, f"idle for {idle_s:g} s")

    # ------------------------------------------------------------------ requests
    def _note(self, kind: str, text: str, *args: object) -> None:
        """Log a refusal in one line: the first ten of each kind, then every power of two."""
        n = self._logged[kind] = self._logged.get(kind, 0) + 1
        if n <= 10 or n & (n - 1) == 0:
            log.warning(text + (f" ({n} so far)" if n > 10 else ""), *args)

    async def _reply_error(self, client: str, request_id: str, error: str) -> None:
        self.stats.errors += 1
        await self.bus.publish(DecisionReply(request_id=request_id, client=client, error=error), qos=1)

    async def _on_request(self, message: Message) -> None:
        self.stats.requests += 1
        problem = request_problem(message, self.limits)
        ev = message.event
        if problem is not None:
            self.stats.refused += 1
            self._note(
                "refused",
                "refused a decision request on %s from %s: %s",
                _short(message.topic),
                _short(message.origin),
                problem,
            )
            if (
                isinstance(ev, DecisionRequest)
                and segment_problem(ev.client) is None
                and message.topic == request_topic(ev.client)
                and isinstance(ev.request_id, str)
                and 0 < len(ev.request_id) <= MAX_REQUEST_ID_CHARS
                and ev.request_id.isprintable()
            ):
                await self._reply_error(ev.client, ev.request_id, f"refused: {problem}")
            return
        assert isinstance(ev, DecisionRequest)
        now = self.bus.clock.now()
        c = self._clients.get(ev.client)
        if c is not None and c.run != ev.run:
            if not (c.idle and now - c.last >= self.limits.client_idle_s):
                self.stats.collisions += 1
                self._note(
                    "collision",
                    "refused a request for client %s from another run (%s)",
                    ev.client,
                    _short(ev.run),
                )
                await self._reply_error(
                    ev.client,
                    ev.request_id,
                    f"client id {ev.client!r} is in use by another run; client ids must be unique per run",
                )
                return
            self.stats.clients_expired += 1
            self._forget(c, "idle, its id taken by a new run")
            c = None
        if c is not None:
            cached = c.cache.get(ev.request_id)
            if cached is not None:
                c.cache.move_to_end(ev.request_id)
                c.last = now
                self.stats.duplicates += 1
                c.counts["duplicates"] += 1
                c.retries_after_reply += 1
                if c.retries_after_reply == 4 and c.counts["decided"] + c.counts["feedback"] <= 2:
                    # Answered, and asked again and again from the start: the replies do not reach it.
                    self.stats.unreachable_clients += 1
                    log.warning(
                        "client %s keeps retrying requests that were answered: the replies on %s do not "
                        "reach it (may it read that topic? check the broker's ACL)",
                        c.name,
                        reply_topic(c.name),
                    )
                await self.bus.publish(cached, qos=1)
                return
            if ev.request_id in c.pending:
                self.stats.duplicates_in_progress += 1
                return
        try:
            c = self._client(ev.client, ev.run, now)
        except HriError as exc:
            await self._reply_error(ev.client, ev.request_id, str(exc))
            return
        if c is None:
            self._note(
                "full", "refused new client %s: %d clients, none idle", ev.client, self.limits.max_clients
            )
            await self._reply_error(
                ev.client, ev.request_id, f"decision service busy: {self.limits.max_clients} clients"
            )
            return
        c.last = now
        if self.limits.client_rate > 0:
            c.tokens = min(
                float(self.limits.client_burst), c.tokens + (now - c.refill) * self.limits.client_rate
            )
            c.refill = now
            if c.tokens < 1.0:
                self.stats.rate_limited += 1
                c.counts["dropped"] += 1
                self._note("rate", "client %s over its rate limit: request dropped", ev.client)
                return
            c.tokens -= 1.0
        try:
            c.queue.put_nowait(ev)
        except asyncio.QueueFull:
            self.stats.overloaded += 1
            c.counts["dropped"] += 1
            self._note("overload", "client %s sends faster than it is served: request dropped", ev.client)
            if now - c.overload_reply >= 1.0:  # tell it, at most once a second
                c.overload_reply = now
                await self._reply_error(
                    ev.client, ev.request_id, "decision service overloaded by this client"
                )
            return
        c.pending.add(ev.request_id)

    async def _worker(self, c: _Client) -> None:
        while True:
            ev = await c.queue.get()
            c.busy = True
            try:
                reply = await self._apply(c, ev)
                c.cache[ev.request_id] = reply
                while len(c.cache) > self.cache_size:
                    c.cache.popitem(last=False)
                c.pending.discard(ev.request_id)
                await self.bus.publish(reply, qos=1)
            finally:
                c.busy = False
                c.last = self.bus.clock.now()
            # Let the other clients' workers (and the intake) run: one request per turn.
            await asyncio.sleep(0)

    async def _decide(self, c: _Client, ctx: DecisionContext) -> Decision:
        """``c.module.decide(ctx)`` off the event loop, within the deadline (see the module docs)."""
        if self.bus.clock.virtual:  # virtual time only moves while the loop waits: decide inline
            return await c.module.decide(ctx)
        loop = asyncio.get_running_loop()
        done: asyncio.Future[Decision] = loop.create_future()

        def settle(ok: bool, value: Any) -> None:
            if not done.done():
                if ok:
                    done.set_result(value)
                else:
                    done.set_exception(value)

        def work() -> None:
            value: Decision | BaseException
            try:
                ok, value = True, decide_now(c.module, ctx)
            except BaseException as exc:  # noqa: BLE001 - handed to the waiting request
                ok, value = False, exc
            c.deciding = False  # before the reply can go out: the next request may call the module
            with contextlib.suppress(RuntimeError):  # the loop is gone: nobody waits any more
                loop.call_soon_threadsafe(settle, ok, value)

        c.deciding = True
        threading.Thread(target=work, name=f"decide:{c.name}", daemon=True).start()
        deadline = self.limits.decision_deadline_s
        try:
            # Not asyncio.wait_for: on Python 3.11 it returns the result, and swallows the
            # cancellation, when the task is cancelled just as the decision arrives; stop() then
            # waited for ever for a worker that went on serving (seen under a flood).
            async with asyncio.timeout(deadline):
                return await asyncio.shield(done)
        except TimeoutError:
            self.stats.timeouts += 1
            c.counts["timeouts"] += 1
            raise DecisionTimeout(f"no decision within the service's deadline of {deadline:g} s") from None

    async def _apply(self, c: _Client, ev: DecisionRequest) -> DecisionReply:
        t0 = time.perf_counter()
        try:
            if c.deciding:  # never two calls of one client's module at once
                raise DecisionTimeout(
                    "this client's previous decision is still running (it took longer than the deadline)"
                )
            if not c.ready:
                await c.module.setup()
                c.ready = True
            if ev.kind == "decide":
                ctx = DecisionContext.from_dict(ev.context)
                decision: Decision = await self._decide(c, ctx)
                if decision.action not in ctx.candidates:
                    raise ValueError(f"module chose {decision.action!r}, not a candidate")
                self.stats.decided += 1
                c.counts["decided"] += 1
                data = decision.to_dict()
                data["elapsed_ms"] = round((time.perf_counter() - t0) * 1000, 3)
                data["module"] = self.module_name
                return DecisionReply(request_id=ev.request_id, client=c.name, decision=data)
            if ev.kind == "feedback":
                await c.module.feedback(decode_feedback(ev.context))
                self.stats.feedback += 1
                c.counts["feedback"] += 1
            else:
                await c.module.end_talk(int(ev.context.get("talk", 0)))
                self.stats.end_talks += 1
                c.counts["end_talks"] += 1
            return DecisionReply(request_id=ev.request_id, client=c.name, decision={})
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # noqa: BLE001 - the client gets the error and falls back
            self.stats.errors += 1
            c.counts["errors"] += 1
            error = f"{type(exc).__name__}: {_short(str(exc), 200)}"
            self._note(
                "failed", "request %s (%s) from %s failed: %s", _short(ev.request_id), ev.kind, c.name, error
            )
            return DecisionReply(request_id=ev.request_id, client=c.name, error=error)

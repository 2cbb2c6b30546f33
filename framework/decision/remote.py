"""A decision module that asks a remote decision service (``--decision remote``).

:class:`RemoteDecision` sends each decision point's context as a
:class:`~framework.core.events.DecisionRequest` with a fresh id and waits for the
:class:`~framework.core.events.DecisionReply` of :mod:`framework.decision.service` on
``decision/reply/{client}`` (requests go to ``decision/request/{client}``, protocol 2). The client
id is the MQTT transport's client id by default - unique per run, and the identity a broker ACL
can check. A request that is not answered within ``retry_s`` is sent again
*with the same id* (the service answers a retry from its reply cache and never applies a request
twice); when ``deadline_s`` has passed without an answer - the service is down, the broker is
unreachable, the service answered with an error - the module decides with a local **fallback**
policy (``fixed``, ``random`` or ``mpc-local``) and says so in the decision's ``reason``, which
the transcript and the event log show. The interview never hangs on the network.

Feedback and end-of-talk are forwarded the same way (acknowledged requests with ids, so the
service's per-client adaptation works remotely); they are also given to the fallback module, so
an adaptive local fallback stays current. While the service is not answering (the last decision
fell back), they get one short attempt (``retry_s``) instead of their full deadline, so a dead
service does not slow the interview down.

Deadlines are **wall seconds**, whatever the clock's speed: the network does not run faster
when the simulation does. They are awaited through the clock (``clock.timeout``), scaled by a
:class:`~framework.core.clock.WallClock`'s speed. Over MQTT the bus must use a wall clock (the
transport refuses a virtual one); an in-process service on the same bus works in virtual time.
"""

from __future__ import annotations

import asyncio
import logging
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from framework.core.bus import EventBus, Subscription
from framework.core.clock import Clock
from framework.core.errors import ConfigError
from framework.core.events import DecisionReply, DecisionRequest, LogMessage, Message
from framework.core.topics import segment_problem, unique_id
from framework.core.transport import InProcessTransport
from framework.decision.module import (
    DECISION_MODULES,
    Decision,
    DecisionContext,
    DecisionModule,
    Feedback,
    register_decision_module,
)
from framework.decision.service import REQUEST_TOPIC, encode_feedback, reply_topic, request_topic

log = logging.getLogger("adaptive_hri.remote_decision")

FALLBACKS = ("fixed", "random", "mpc-local")


def _default_client(bus: EventBus) -> str:
    """The transport's own client id (an MQTT client id, which a broker ACL can bind to the
    request topic), else the bus origin, else a new random id: unique per run in every case."""
    transport_id = getattr(bus.transport, "client_id", None)
    if isinstance(transport_id, str) and transport_id:
        return transport_id
    if bus.origin and bus.origin != "local":
        return bus.origin
    return unique_id("robot")


@register_decision_module
class RemoteDecision(DecisionModule):
    """Decide through a remote decision service, with a local fallback (see module docs)."""

    name = "remote"

    def __init__(
        self,
        bus: EventBus | None = None,
        clock: Clock | None = None,
        *,
        deadline_s: float = 2.0,
        retry_s: float = 0.25,
        fallback: str = "fixed",
        client_id: str | None = None,
        seed: int = 0,
        fallback_options: dict[str, Any] | None = None,
        feedback_deadline_s: float | None = None,
        end_talk_deadline_s: float = 30.0,
        default_model: Callable[[], Path] | None = None,
    ) -> None:
        if bus is None:
            raise ConfigError(
                "the remote decision module needs a bus that reaches the decision service (a broker)"
            )
        if fallback not in FALLBACKS:
            raise ConfigError(f"remote decision: fallback {fallback!r} is not one of {', '.join(FALLBACKS)}")
        for label, value in (
            ("deadline_s", deadline_s),
            ("retry_s", retry_s),
            ("end_talk_deadline_s", end_talk_deadline_s),
        ):
            if not value > 0:
                raise ConfigError(f"remote decision: {label} must be positive (got {value})")
        self.bus = bus
        self.clock = clock or bus.clock
        self.deadline_s = float(deadline_s)
        self.retry_s = min(float(retry_s), self.deadline_s)
        self.feedback_deadline_s = float(feedback_deadline_s or deadline_s)
        self.end_talk_deadline_s = float(end_talk_deadline_s)
        self.fallback_name = fallback
        self.fallback_options = dict(fallback_options or {})
        self.default_model = default_model
        self.seed = seed
        self.client = client_id or _default_client(bus)
        problem = segment_problem(self.client)
        if problem is not None:
            raise ConfigError(f"remote decision: option 'client_id' {problem} (it is an MQTT topic level)")
        self._nonce = uuid.uuid4().hex[:16]  # this run's id at the service ("run" of every request)
        self._n = 0
        self._pending: dict[str, asyncio.Future[DecisionReply]] = {}
        self._fallback: DecisionModule | None = None
        self._sub: Subscription | None = None
        self._degraded = False
        self.stats: dict[str, int] = {
            "requests": 0,
            "sent": 0,
            "retries": 0,
            "answered": 0,
            "fallbacks": 0,
            "errors": 0,
            "late_replies": 0,
            "unacknowledged": 0,
        }
        self.last_roundtrip_ms: float | None = None

    # ------------------------------------------------------------------ lifecycle
    async def setup(self) -> None:
        if self.clock.virtual and not isinstance(self.bus.transport, InProcessTransport):
            raise ConfigError(
                "the remote decision module cannot wait for the network in virtual time: "
                "a run over a broker must use a wall clock (real time, optionally sped up)"
            )
        self._fallback = self._make_fallback()
        await self._fallback.setup()
        self._sub = self.bus.on(
            reply_topic(self.client), self._on_reply, name=f"remote-decision:{self.client}"
        )

    def _make_fallback(self) -> DecisionModule:
        """The local fallback module, built through the registry like any decision module."""
        name = "mpc" if self.fallback_name == "mpc-local" else self.fallback_name
        provided = {"seed": self.seed, "clock": self.clock, "model": self.default_model}
        module: DecisionModule = DECISION_MODULES.build(name, self.fallback_options, provided=provided)
        return module

    async def shutdown(self) -> None:
        if self._sub is not None:
            self._sub.close()
            self._sub = None
        for fut in self._pending.values():
            if not fut.done():
                fut.cancel()
        self._pending.clear()
        if self._fallback is not None:
            await self._fallback.shutdown()

    # ------------------------------------------------------------------ plumbing
    def _on_reply(self, message: Message) -> None:
        ev = message.event
        if not isinstance(ev, DecisionReply):
            return
        fut = self._pending.get(ev.request_id)
        if fut is None or fut.done():
            self.stats["late_replies"] += 1
            return
        fut.set_result(ev)

    def _clock_seconds(self, wall_seconds: float) -> float:
        """Clock seconds that last ``wall_seconds`` (a WallClock with speed s: s x wall)."""
        return wall_seconds * float(getattr(self.clock, "speed", 1.0) or 1.0)

    def _new_id(self) -> str:
        self._n += 1
        return f"{self.client}:{self._nonce}:{self._n}"

    async def _call(
        self, kind: str, context: dict[str, Any], deadline_s: float
    ) -> tuple[DecisionReply | None, int]:
        """Send a request, retrying with the same id, until answered or ``deadline_s`` (wall) passed."""
        rid = self._new_id()
        fut: asyncio.Future[DecisionReply] = asyncio.get_running_loop().create_future()
        self._pending[rid] = fut
        request = DecisionRequest(
            request_id=rid, client=self.client, context=context, kind=kind, run=self._nonce
        )
        clock = self.clock
        start = clock.now()
        deadline = self._clock_seconds(deadline_s)
        attempts = 0
        max_attempts = int(deadline_s / self.retry_s) + 2  # also bounds a clock that does not move
        try:
            while True:
                remaining = deadline - (clock.now() - start)
                if remaining <= 0 or attempts >= max_attempts:
                    return None, attempts
                attempts += 1
                self.stats["sent"] += 1
                if attempts > 1:
                    self.stats["retries"] += 1
                await self.bus.publish(request, qos=1)
                try:
                    async with clock.timeout(min(self._clock_seconds(self.retry_s), remaining)):
                        reply = await asyncio.shield(fut)
                    return reply, attempts
                except TimeoutError:
                    continue
        finally:
            self._pending.pop(rid, None)
            if not fut.done():
                fut.cancel()

    def _note(self, ok: bool, why: str = "") -> None:
        """Tell the transcript when the service stops answering and when it is back."""
        if not ok and not self._degraded:
            self._degraded = True
            hint = ""
            if "did not answer" in why:
                hint = (
                    f" (is it running? may this client read {reply_topic(self.client)} and write "
                    f"{request_topic(self.client)}, under the topic prefix, on the broker? check its ACL)"
                )
            self.bus.publish_nowait(
                LogMessage(
                    level="warning",
                    message=f"remote decision: {why}{hint}; using the local {self.fallback_name} policy",
                )
            )
        elif ok and self._degraded:
            self._degraded = False
            self.bus.publish_nowait(LogMessage(message="remote decision: the decision service answers again"))

    # ------------------------------------------------------------------ decision module API
    async def decide(self, context: DecisionContext) -> Decision:
        self.stats["requests"] += 1
        t0 = time.perf_counter()
        reply, attempts = await self._call("decide", context.to_dict(), self.deadline_s)
        why = ""
        if reply is not None and reply.error is None:
            try:
                decision = Decision.from_dict(reply.decision)
            except (KeyError, TypeError, ValueError) as exc:
                why = f"the decision service sent an unreadable decision ({exc})"
            else:
                if decision.action in context.candidates:
                    self.stats["answered"] += 1
                    self.last_roundtrip_ms = (time.perf_counter() - t0) * 1000
                    self._note(True)
                    retried = f", {attempts} attempts" if attempts > 1 else ""
                    module = reply.decision.get("module", "service")
                    return Decision(
                        action=decision.action,
                        scores=decision.scores,
                        predicted=decision.predicted,
                        reason=f"remote {module}{retried}: {decision.reason}".rstrip(": "),
                        plan=decision.plan,
                    )
                why = f"the decision service chose {decision.action!r}, which is not a candidate"
        elif reply is not None:
            self.stats["errors"] += 1
            why = f"the decision service failed: {reply.error}"
        else:
            why = (
                f"the decision service did not answer within {self.deadline_s:g} s "
                f"({attempts} attempt{'s' if attempts != 1 else ''})"
            )
        self.stats["fallbacks"] += 1
        self._note(False, why)
        assert self._fallback is not None, "setup() was not called"
        local = await self._fallback.decide(context)
        return Decision(
            action=local.action,
            scores=local.scores,
            predicted=local.predicted,
            reason=f"fallback to local {self.fallback_name} policy: {why}"
            + (f"; {local.reason}" if local.reason else ""),
            plan=local.plan,
        )

    def _ack_deadline(self, deadline_s: float) -> float:
        """While the service is not answering, acknowledgements get one short attempt only."""
        return min(deadline_s, self.retry_s) if self._degraded else deadline_s

    async def feedback(self, feedback: Feedback) -> None:
        if self._fallback is not None:
            await self._fallback.feedback(feedback)
        reply, _ = await self._call(
            "feedback", encode_feedback(feedback), self._ack_deadline(self.feedback_deadline_s)
        )
        if reply is None or reply.error:
            self.stats["unacknowledged"] += 1
            # while the service is known not to answer (the decision fell back and said so once),
            # a missing acknowledgement is no news: logged at debug level only
            report = log.debug if self._degraded and reply is None else log.warning
            report(
                "decision service did not take feedback for round %d: %s",
                feedback.context.round,
                reply.error if reply else "no answer",
            )

    async def end_talk(self, talk: int) -> None:
        if self._fallback is not None:
            await self._fallback.end_talk(talk)
        deadline = self._ack_deadline(self.end_talk_deadline_s)
        reply, _ = await self._call("end_talk", {"talk": talk}, deadline)
        if reply is None or reply.error:
            self.stats["unacknowledged"] += 1
            msg = reply.error if reply else f"no answer within {deadline:g} s"
            self.bus.publish_nowait(
                LogMessage(
                    level="warning",
                    message=f"remote decision: end of talk {talk} not acknowledged "
                    f"by the decision service ({msg})",
                )
            )


# The request topic is part of this module's protocol too.
__all__ = ["RemoteDecision", "FALLBACKS", "REQUEST_TOPIC", "request_topic"]

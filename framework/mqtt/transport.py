"""The event bus over MQTT (aiomqtt 2.x against a real broker such as Mosquitto).

:class:`MqttTransport` implements :class:`framework.core.transport.Transport`, so a bus, a planner or a
decision module never changes when a run is split across processes or machines. What goes over
the wire is exactly the in-process contract: every locally published event is sent as its JSON
envelope (:class:`framework.core.events.Message`, schema version ``v`` included) on the MQTT topic
``{prefix}/{event topic}`` (``hri/decision/request``, ``hri/perception/camera/gaze``, ...);
every remote envelope on a topic the local bus subscribes to is handed to
:meth:`framework.core.bus.EventBus.deliver`.

Receiving (what a peer can make us do)
    A received message is dispatched by the MQTT topic it arrived on, never by what its payload
    claims: it is dropped and counted (``stats()["rejected"]``) when that topic is outside the
    prefix or outside what this transport subscribes to (``remote_topics`` when given), or when
    the envelope's ``topic`` - or the topic its event would have - is another one. Payloads are
    bounded before they are used (:class:`~framework.core.events.JsonLimits`: ``max_payload``
    bytes, nesting depth, number of values); what does not fit is a counted ``decode_error``.
    Received messages wait unparsed in bounded queues - ``topic_backlog`` messages per topic
    with ``fair_receive`` (the decision service: one topic per client), else one queue for the
    connection, and ``max_incoming`` in all - and are handled one per topic in turn: a peer
    flooding its topic loses its own oldest messages (``dropped_incoming``) at no parsing cost
    and delays another topic's message by at most one of its own.

Delivery
    QoS is chosen per topic by ``qos_rules`` (first matching pattern wins): QoS 1 (at least once)
    for commands, decisions and planner events (``decision/#``, ``robot/+/action``,
    ``robot/+/state``, ``planner/#``, ``system/#``), QoS 0 for high-rate perception. Messages of
    one transport are published in order. MQTT 5's *no local* subscription option keeps the broker
    from echoing our own messages back; ``bus.deliver`` also ignores our own origin. A bus that
    still has the default origin ``"local"`` gets the transport's client id as its origin, so two
    processes never mistake each other's events for their own.

Connection
    A background task owns the client. :meth:`start` waits for the first connection (at most
    ``connect_timeout`` seconds) and raises a one-line :class:`~framework.core.errors.ConfigError` if
    the broker is unreachable or refuses us (bad user name or password, not authorised, TLS
    failure), or refuses a subscription given in ``remote_topics`` (a SUBACK failure code, e.g.
    a broker ACL that denies reading it). After that, a lost connection is retried with
    exponential back-off (``backoff_initial`` doubling up to ``backoff_max``) and every
    subscription is renewed on the new connection; the transport never gives up while the run
    lasts - except when the broker says another client connected with our client id ("session
    taken over"): two processes with one client id would otherwise take the connection from
    each other forever, so this one stops, logs it as an error and tells the local bus.

Refusals
    A subscription the broker refuses later (SUBACK failure) and a QoS 1 message it refuses to
    take (an MQTT 5 PUBACK failure code, e.g. an ACL that denies writing the topic) are
    counted (``refused_subscriptions``, ``refused_publishes``), logged, and reported once per
    topic to local subscribers as a warning :class:`~framework.core.events.LogMessage` (the
    transcript and the event log show it); :meth:`refusals` lists them.

Outage policy
    Published events go through one bounded outgoing queue (``outage_buffer`` messages). While
    the broker is unreachable they wait there and are sent, in order, after reconnecting;
    messages that were in flight when the connection broke are queued again (QoS 1 may thus
    arrive twice - receivers of requests deduplicate by id). When the queue is full the oldest
    QoS 0 message is dropped (the oldest message if there is none); every drop is counted
    (``stats()["dropped"]``), logged, and reported as an :class:`~framework.core.events.OverflowEvent`
    (``subscriber="mqtt-outbox:<client id>"``) to local subscribers at the 1st, 10th, 100th and
    every 1000th drop - never silently. :meth:`stop` flushes the queue for up to
    ``flush_timeout`` seconds.

Time
    Network time is real time: timeouts here are wall seconds whatever the clock's speed, and a
    bus with a :class:`~framework.core.clock.VirtualClock` is refused (virtual time would jump past
    every network wait). Run with a :class:`~framework.core.clock.WallClock` (``--realtime``,
    optionally ``--speed N``).

Mosquitto's own ``max_queued_messages`` (default 1000) silently drops QoS 1 messages for a
subscriber that falls behind: raise it in ``mosquitto.conf`` for high-rate deployments
(see ``docs/distributed.md``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import ssl
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import aiomqtt
from paho.mqtt.enums import MQTTErrorCode
from paho.mqtt.subscribeoptions import SubscribeOptions

from framework.core.errors import ConfigError
from framework.core.events import EventError, JsonLimits, LogMessage, Message, OverflowEvent
from framework.core.topics import matches, segment_problem, topic_problem, unique_id, validate_pattern
from framework.core.transport import Endpoint, Transport
from framework.mqtt.broker_url import BrokerUrl, parse_broker_url, with_options

log = logging.getLogger("adaptive_hri.mqtt")
#: paho/aiomqtt's own messages ("failed to receive on socket", ...) repeat what this module
#: reports in its own words; they are kept out of the way unless asked for.
client_log = logging.getLogger("adaptive_hri.mqtt.client")
client_log.setLevel(logging.CRITICAL)
client_log.propagate = False

#: Default QoS per topic pattern (first match wins).
DEFAULT_QOS_RULES: tuple[tuple[str, int], ...] = (
    ("decision/#", 1),
    ("robot/+/action", 1),
    ("robot/+/state", 1),
    ("planner/#", 1),
    ("system/#", 1),
    ("#", 0),
)

_NOT_AUTH = "not authorised: wrong user name or password, or this user may not connect"
_BAD_LOGIN = "bad user name or password"
#: CONNACK refusals (MQTT 3.1.1 return codes and MQTT 5 reason codes). Mosquitto answers a wrong
#: password with "not authorised" in both protocol versions.
_CONNACK_REASONS = {
    4: _BAD_LOGIN,
    5: _NOT_AUTH,
    134: _BAD_LOGIN,
    135: _NOT_AUTH,
    133: "client identifier not valid",
    136: "server unavailable",
    137: "server busy",
    138: "banned",
    140: "bad authentication method",
}


@dataclass
class TransportStats:
    """Counters of one transport (``MqttTransport.stats()`` returns them as a dict)."""

    published: int = 0  # messages acknowledged (QoS 1) or written (QoS 0) to the broker
    received: int = 0  # messages received from the broker
    delivered: int = 0  # received messages handed to the local bus
    decode_errors: int = 0  # received payloads that are not valid envelopes (or over the limits)
    rejected: int = 0  # received envelopes on a topic other than they claim, or not subscribed to
    dropped_incoming: int = 0  # received messages dropped because they came faster than handled
    refused_subscriptions: int = 0  # SUBACK failures (e.g. a broker ACL)
    refused_publishes: int = 0  # QoS 1 messages the broker refused (MQTT 5 PUBACK failures)
    unsendable: int = 0  # local events whose topic MQTT cannot carry (dropped, never sent)
    dropped: int = 0  # messages dropped because the outgoing queue was full
    requeued: int = 0  # in-flight messages queued again after a lost connection
    connects: int = 0  # successful connections (1 + reconnections)
    reconnects: int = 0
    connect_failures: int = 0
    buffered: int = 0  # messages waiting in the outgoing queue now
    connected: bool = False


#: MQTT 5 DISCONNECT reason "session taken over": another client connected with our client id.
_TAKEN_OVER = 142


def default_client_id(prefix: str = "hri") -> str:
    """Unique per run: ``<prefix>-<host>-<pid>-<random>`` (see :func:`~framework.core.topics.unique_id`);
    MQTT client ids must not collide, and this one is also the robot's topic level."""
    return unique_id(prefix)


class _Broken(Exception):
    """The connection broke while publishing."""


class MqttTransport(Transport):
    """Forward bus events to an MQTT broker and deliver remote ones (see module docs)."""

    def __init__(
        self,
        url: str | BrokerUrl,
        *,
        prefix: str = "hri",
        client_id: str | None = None,
        ca_file: str | Path | None = None,
        cert_file: str | Path | None = None,
        key_file: str | Path | None = None,
        insecure: bool | None = None,
        outage_buffer: int = 1000,
        qos_rules: Sequence[tuple[str, int]] = DEFAULT_QOS_RULES,
        remote_topics: Sequence[str] | None = None,
        forward_topics: Sequence[str] = ("#",),
        connect_timeout: float = 5.0,
        keepalive: int = 10,
        backoff_initial: float = 0.05,
        backoff_max: float = 0.5,
        max_inflight: int = 64,
        flush_timeout: float = 2.0,
        protocol: int = 5,
        password: str | None = None,
        max_payload: int = 256 * 1024,
        max_incoming: int = 10_000,
        topic_backlog: int = 64,
        fair_receive: bool = False,
    ) -> None:
        if isinstance(url, BrokerUrl):
            self.url = url
            if any(v is not None for v in (ca_file, cert_file, key_file, insecure, password)):
                self.url = with_options(
                    url,
                    ca_file=ca_file,
                    cert_file=cert_file,
                    key_file=key_file,
                    insecure=insecure,
                    password=password,
                )
        else:
            self.url = parse_broker_url(
                url,
                ca_file=ca_file,
                cert_file=cert_file,
                key_file=key_file,
                insecure=insecure,
                password=password,
            )
        if client_id is not None and (problem := segment_problem(client_id)) is not None:
            raise ConfigError(f"MQTT client id {client_id!r}: {problem}")
        if max_payload < 1024 or max_incoming < 1 or topic_backlog < 1:
            raise ConfigError(
                "max_payload must be at least 1024 bytes, max_incoming and topic_backlog at least 1"
            )
        prefix = prefix.strip("/")
        if any(c in prefix for c in "+#"):
            raise ConfigError(f"MQTT topic prefix {prefix!r} must not contain wildcards")
        if outage_buffer < 1:
            raise ConfigError("outage_buffer must be at least 1")
        if protocol not in (4, 5):
            raise ConfigError("MQTT protocol must be 4 (3.1.1) or 5")
        for pattern, q in qos_rules:
            validate_pattern(pattern)
            if q not in (0, 1, 2):
                raise ConfigError(f"QoS for {pattern!r} must be 0, 1 or 2")
        for pattern in [*(remote_topics or ()), *forward_topics]:
            validate_pattern(pattern)
        self.prefix = prefix
        self.client_id = client_id or default_client_id()
        self.outage_buffer = outage_buffer
        self.qos_rules = tuple(qos_rules)
        self.remote_topics = tuple(remote_topics) if remote_topics is not None else None
        self.forward_topics = tuple(forward_topics)
        self.connect_timeout = connect_timeout
        self.keepalive = keepalive
        self.backoff_initial = backoff_initial
        self.backoff_max = backoff_max
        self.max_inflight = max_inflight
        self.flush_timeout = flush_timeout
        self.protocol = protocol
        self.limits = JsonLimits(max_bytes=max_payload)
        self.max_incoming = max_incoming
        self.topic_backlog = topic_backlog
        self.fair_receive = fair_receive
        self._inbox: dict[str, deque[tuple[str, Any]]] = {}  # insertion order = round-robin order
        self._inbox_size = 0
        self._inbox_ready: asyncio.Event | None = None
        self.origin = ""
        self._refused: dict[str, str] = {}  # MQTT topic -> why the broker refused it
        self._taken_over = False
        self._stats = TransportStats()
        self._outbox: deque[tuple[str, bytes, int]] = deque()
        self._patterns: set[str] = set(self.remote_topics or ())
        self._qos_cache: dict[str, int] = {}
        self._bus: Endpoint | None = None
        self._client: aiomqtt.Client | None = None
        self._task: asyncio.Task[None] | None = None
        self._wake: asyncio.Event | None = None
        self._stop_evt: asyncio.Event | None = None
        self._idle: asyncio.Event | None = None
        self._first: asyncio.Future[None] | None = None
        self._inflight: dict[asyncio.Task[None], tuple[str, bytes, int]] = {}
        self._stopping = False

    # ------------------------------------------------------------------ helpers
    def mqtt_topic(self, topic: str) -> str:
        return f"{self.prefix}/{topic}" if self.prefix else topic

    def bus_topic(self, mqtt_topic: str) -> str | None:
        if not self.prefix:
            return mqtt_topic
        head = self.prefix + "/"
        return mqtt_topic[len(head) :] if mqtt_topic.startswith(head) else None

    def qos_for(self, topic: str) -> int:
        q = self._qos_cache.get(topic)
        if q is None:
            q = next((qq for p, qq in self.qos_rules if matches(p, topic)), 0)
            if len(self._qos_cache) > 10_000:
                self._qos_cache.clear()
            self._qos_cache[topic] = q
        return q

    def stats(self) -> dict[str, Any]:
        """Counters (see :class:`TransportStats`); ``buffered`` is the current queue length."""
        self._stats.buffered = len(self._outbox)
        self._stats.connected = self._client is not None
        return asdict(self._stats)

    @property
    def connected(self) -> bool:
        return self._client is not None

    def refusals(self) -> dict[str, str]:
        """MQTT topics the broker refused (subscribing or publishing), with the reason."""
        return dict(self._refused)

    def _tell_bus(self, level: str, text: str) -> None:
        """Report a problem to local subscribers (the transcript and the event log)."""
        bus = self._bus
        if bus is not None:
            ev = LogMessage(level=level, message=text)
            bus.deliver(Message(ev.topic, ev, bus.clock.now(), 0, origin=f"{self.origin}#mqtt"))

    def _refuse(self, what: str, topic: str, reason: object) -> str:
        """Record and report a refused subscription or publication (once per topic)."""
        why = f"{reason}".lower() or "refused"
        text = (
            f"the MQTT broker {self.url.address} refused {what} {topic} ({why}); "
            "check the broker's ACL for this user"
        )
        if topic not in self._refused:
            self._refused[topic] = why
            log.warning("%s", text)
            self._tell_bus("warning", text)
        return text

    def _describe(self, exc: BaseException) -> str:
        if isinstance(exc, TimeoutError):
            return f"no answer within {self.connect_timeout:g} s (is {self.url.address} the broker?)"
        rc = getattr(exc, "rc", None)
        code = getattr(rc, "value", rc)
        if isinstance(exc, aiomqtt.MqttCodeError) and isinstance(code, int) and code in _CONNACK_REASONS:
            why = _CONNACK_REASONS[code]
            hint = " (check mqtt://USER:PASSWORD@host in the broker URL)" if "password" in why else ""
            return f"the broker refused the connection: {why}{hint}"
        text = str(exc)
        low = text.lower()
        if "refused" in low and "errno" in low:
            return "connection refused (is the broker running and listening there?)"
        if "name or service not known" in low or "nodename nor servname" in low or "errno -2" in low:
            return f"unknown host {self.url.host!r}"
        if "timed out" in low:
            return f"no answer within {self.connect_timeout:g} s"
        if "ssl" in low or "certificate" in low or isinstance(exc, ssl.SSLError):
            return f"TLS handshake failed: {text}"
        return text or type(exc).__name__

    # ------------------------------------------------------------------ lifecycle
    async def start(self, bus: Endpoint) -> None:
        if bus.clock.virtual:
            raise ConfigError(
                "the MQTT transport needs a wall clock: virtual time cannot wait for the "
                "network (run in real time, optionally sped up)"
            )
        self._bus = bus
        if bus.origin == "local":
            bus.origin = self.client_id
        self.origin = bus.origin
        loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        self._inbox_ready = asyncio.Event()
        self._stop_evt = asyncio.Event()
        self._idle = asyncio.Event()
        self._idle.set()
        self._stopping = False
        self._first = loop.create_future()
        self._task = loop.create_task(self._run(), name=f"mqtt:{self.client_id}")
        try:
            await self._first
        except BaseException:
            self._stopping = True
            self._stop_evt.set()
            with contextlib.suppress(BaseException):
                await self._task
            raise

    async def stop(self) -> None:
        """Send what is queued (up to ``flush_timeout`` s), then disconnect cleanly."""
        if self._task is None:
            return
        if self._client is not None and (self._outbox or self._inflight):
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(self.flush_timeout):  # wall seconds on purpose
                    while self._outbox or self._inflight:
                        assert self._idle is not None
                        self._idle.clear()
                        await self._idle.wait()
        left = len(self._outbox) + len(self._inflight)
        if left:
            log.warning(
                "MQTT transport %s stopped with %d unsent events (broker %s unreachable)",
                self.client_id,
                left,
                self.url,
            )
        self._stopping = True
        assert self._stop_evt is not None
        self._stop_evt.set()
        task, self._task = self._task, None
        with contextlib.suppress(asyncio.CancelledError):
            await task

    async def _sleep_or_stop(self, seconds: float) -> None:
        assert self._stop_evt is not None
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(seconds):
                await self._stop_evt.wait()

    def _make_client(self) -> aiomqtt.Client:
        u = self.url
        tls_params = None
        if u.tls:
            tls_params = aiomqtt.TLSParameters(
                ca_certs=u.ca_file, certfile=u.cert_file, keyfile=u.key_file, cert_reqs=ssl.CERT_REQUIRED
            )
        client = aiomqtt.Client(
            u.host,
            u.port,
            username=u.username,
            password=u.password,
            identifier=self.client_id,
            protocol=aiomqtt.ProtocolVersion.V5 if self.protocol == 5 else aiomqtt.ProtocolVersion.V311,
            timeout=self.connect_timeout,
            keepalive=self.keepalive,
            clean_start=True,
            tls_params=tls_params,
            tls_insecure=True if (u.tls and u.insecure) else None,
            logger=client_log,
            socket_options=((socket.IPPROTO_TCP, socket.TCP_NODELAY, 1),),
        )
        client.pending_calls_threshold = self.max_inflight + 16  # we bound in-flight calls ourselves
        self._watch_pubacks(client)
        client._client.on_message = lambda _c, _u, m: self._take(m)  # our bounded, fair queues
        self._read_in_batches(client._client)
        # paho's own TCP connect timeout (5 s by default) follows ours.
        with contextlib.suppress(AttributeError, RuntimeError):
            client._client.connect_timeout = self.connect_timeout
        return client

    @staticmethod
    def _read_in_batches(paho: Any, batch: int = 512) -> None:
        """Let each socket wake-up read up to ``batch`` packets (paho reads about one per
        in-flight message): under a flood, messages then wait in our per-topic queues, where
        another topic's message is not behind the flood, instead of in the socket's byte stream."""

        def loop_read(max_packets: int = 1) -> MQTTErrorCode:
            for _ in range(batch):
                if paho._sock is None:
                    return MQTTErrorCode.MQTT_ERR_NO_CONN
                rc = paho._packet_read()
                if rc > 0:
                    handled: MQTTErrorCode = paho._loop_rc_handle(rc)
                    return handled
                if rc == MQTTErrorCode.MQTT_ERR_AGAIN:
                    break
            return MQTTErrorCode.MQTT_ERR_SUCCESS

        paho.loop_read = loop_read

    def _watch_pubacks(self, client: aiomqtt.Client) -> None:
        """Count and report QoS 1 messages the broker refuses (aiomqtt ignores PUBACK codes)."""
        paho = client._client
        inner: Any = paho.on_publish

        def on_publish(c: Any, userdata: Any, mid: int, reason_code: Any, properties: Any) -> None:
            if getattr(reason_code, "is_failure", False):
                msg = getattr(c, "_out_messages", {}).get(mid)
                topic = getattr(msg, "topic", b"?")
                topic = topic.decode("utf-8", "replace") if isinstance(topic, bytes) else str(topic)
                self._stats.refused_publishes += 1
                self._refuse("publishing on", topic, getattr(reason_code, "getName", lambda: reason_code)())
            inner(c, userdata, mid, reason_code, properties)

        paho.on_publish = on_publish

    async def _connect(self) -> aiomqtt.Client:
        client = self._make_client()
        async with asyncio.timeout(self.connect_timeout + 1.0):  # backstop; wall seconds on purpose
            await client.__aenter__()
        return client

    async def _run(self) -> None:
        """Own the client: connect, serve, reconnect with back-off until stopped."""
        assert self._first is not None
        backoff = self.backoff_initial
        failures = 0
        short_sessions = 0  # connections closed by the broker within a second, in a row
        while not self._stopping and not self._taken_over:
            try:
                client = await self._connect()
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # noqa: BLE001 - every failure is described, none is fatal later
                msg = f"cannot connect to MQTT broker {self.url}: {self._describe(exc)}"
                if not self._first.done():
                    self._first.set_exception(ConfigError(msg))
                    return
                failures += 1
                self._stats.connect_failures += 1
                if failures == 1 or failures % 20 == 0:
                    log.warning("%s; retrying (attempt %d, back-off %.2f s)", msg, failures, backoff)
                await self._sleep_or_stop(backoff)
                backoff = min(backoff * 2, self.backoff_max)
                continue
            failures = 0
            backoff = self.backoff_initial
            self._stats.connects += 1
            if self._first.done():
                self._stats.reconnects += 1
                log.warning(
                    "MQTT transport %s reconnected to %s; re-subscribed %d topics",
                    self.client_id,
                    self.url,
                    len(self._patterns),
                )
            began = asyncio.get_running_loop().time()
            try:
                await self._session(client)
            finally:
                self._client = None
                self._requeue_inflight()
                with contextlib.suppress(Exception, asyncio.CancelledError):
                    async with asyncio.timeout(1.0):
                        await client.__aexit__(None, None, None)
            if not self._first.done():  # connected but could not even subscribe
                self._first.set_exception(
                    ConfigError(f"MQTT broker {self.url} closed the connection right after connecting")
                )
                return
            if self._taken_over:
                text = (
                    f"another MQTT client connected to {self.url.address} with this client id "
                    f"({self.client_id}) and took over its session; not reconnecting "
                    "(client ids must be unique: two runs must never share one)"
                )
                log.error("%s", text)
                self._tell_bus("error", text)
            elif not self._stopping:
                short = asyncio.get_running_loop().time() - began < 1.0
                short_sessions = short_sessions + 1 if short else 0
                if short_sessions == 3:
                    # What Mosquitto does to two clients with one client id (it does not always
                    # say "session taken over"): report it once, and reconnect slowly from now on.
                    text = (
                        f"the MQTT broker {self.url.address} keeps closing the connection right after "
                        f"connecting: is another client connected with this client id ({self.client_id})? "
                        "Client ids must be unique: two runs must never share one"
                    )
                    log.error("%s", text)
                    self._tell_bus("error", text)
                if short_sessions >= 3:
                    await self._sleep_or_stop(self.backoff_max * 4)
                log.warning(
                    "MQTT transport %s lost the connection to %s; reconnecting", self.client_id, self.url
                )

    async def _session(self, client: aiomqtt.Client) -> None:
        assert self._first is not None and self._stop_evt is not None
        refused: list[str] = []
        try:
            for pattern in sorted(self._patterns):
                why = await self._subscribe(client, pattern)
                if why is not None:
                    refused.append(why)
        except aiomqtt.MqttError as exc:
            log.warning("subscribing failed: %s", exc)
            return
        if refused and not self._first.done() and self.remote_topics is not None:
            self._first.set_exception(ConfigError(refused[0]))
            return
        self._client = client
        if not self._first.done():
            self._first.set_result(None)
        broken: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        tasks: list[asyncio.Future[Any]] = [
            asyncio.create_task(self._watch_disconnect(client), name="mqtt-disconnect"),
            asyncio.create_task(self._receive(client), name="mqtt-receive"),
            asyncio.create_task(self._publish_loop(client, broken), name="mqtt-publish"),
            asyncio.create_task(self._stop_evt.wait(), name="mqtt-stop"),
        ]
        try:
            await asyncio.wait([*tasks, broken], return_when=asyncio.FIRST_COMPLETED)
            receive = tasks[0]  # the disconnect watcher
            if receive.done() and not receive.cancelled() and receive.exception() is not None:
                cause = receive.exception().__cause__  # type: ignore[union-attr]
                rc = getattr(cause, "rc", None)
                if getattr(rc, "value", rc) == _TAKEN_OVER:
                    self._taken_over = True
        finally:
            self._client = None
            for t in tasks:
                t.cancel()
            for t in list(self._inflight):
                t.cancel()
            await asyncio.gather(*tasks, *self._inflight, return_exceptions=True)
            if not broken.done():
                broken.cancel()

    async def _subscribe(self, client: aiomqtt.Client, pattern: str) -> str | None:
        """Subscribe; a refusal (SUBACK code >= 0x80) is reported and described in the result."""
        topic = self.mqtt_topic(pattern)
        granted: Any
        if self.protocol == 5:
            granted = await client.subscribe(topic, options=SubscribeOptions(qos=1, noLocal=True))
        else:
            granted = await client.subscribe(topic, qos=1)
        for code in granted or ():
            value = getattr(code, "value", code)
            if isinstance(value, int) and value >= 0x80:
                self._stats.refused_subscriptions += 1
                name = code.getName() if hasattr(code, "getName") else f"failure code 0x{value:02x}"
                return self._refuse("the subscription to", topic, name)
        return None

    # ------------------------------------------------------------------ receiving
    def _accepts(self, topic: str) -> bool:
        """Whether a message on bus ``topic`` is one this transport subscribed to."""
        return any(matches(p, topic) for p in self._patterns)

    def _take(self, message: Any) -> None:
        """paho's message callback: queue the raw message by topic, cheaply (nothing is parsed).

        Each topic (with ``fair_receive``) or the whole connection has a queue of at most
        ``topic_backlog`` messages, and all of them together at most ``max_incoming``: a peer
        flooding one topic loses its own oldest messages without costing a parse."""
        self._stats.received += 1
        try:
            topic = message.topic
        except UnicodeDecodeError:
            self._reject("<not UTF-8>", "a topic that is not UTF-8")
            return
        key = topic if self.fair_receive else ""
        box = self._inbox.get(key)
        if box is None:
            if self._inbox_size >= self.max_incoming:
                self._drop_incoming(topic)
                return
            box = self._inbox[key] = deque()
        elif len(box) >= self.topic_backlog or self._inbox_size >= self.max_incoming:
            box.popleft()
            self._inbox_size -= 1
            self._drop_incoming(topic)
        box.append((topic, message.payload))
        self._inbox_size += 1
        if self._inbox_ready is not None:
            self._inbox_ready.set()

    def _drop_incoming(self, topic: str) -> None:
        self._stats.dropped_incoming += 1
        n = self._stats.dropped_incoming
        if n & (n - 1) == 0:
            log.warning("messages arrive faster than handled: dropped one on %.120s (%d so far)", topic, n)

    async def _receive(self, client: aiomqtt.Client) -> None:
        """Handle queued messages: one per topic in turn (``fair_receive``) or in arrival order."""
        assert self._bus is not None and self._inbox_ready is not None
        bus = self._bus
        ready = self._inbox_ready
        inbox = self._inbox
        while True:
            while not inbox:
                ready.clear()
                await ready.wait()
            key, box = next(iter(inbox.items()))
            topic_text, payload = box.popleft()
            self._inbox_size -= 1
            del inbox[key]
            if box:  # to the back of the round
                inbox[key] = box
            self._handle(bus, topic_text, payload)
            await asyncio.sleep(0)  # let handlers (and other topics) run between messages

    def _handle(self, bus: Endpoint, mqtt_topic: str, payload: Any) -> None:
        topic = self.bus_topic(mqtt_topic)
        if topic is None or not self._accepts(topic):
            self._reject(mqtt_topic, "a topic this transport does not receive")
            return
        if not isinstance(payload, bytes | bytearray | str):
            payload = b""
        try:
            message = Message.from_json(payload, self.limits)
        except EventError as exc:
            self._stats.decode_errors += 1
            n = self._stats.decode_errors
            if n & (n - 1) == 0:
                log.warning("ignored a bad message on %.120s (%d so far): %.200s", mqtt_topic, n, exc)
            return
        if message.topic != topic or message.event.topic != topic:
            self._reject(mqtt_topic, "an envelope for another topic")
            return
        if message.origin == self.origin:
            return
        bus.deliver(message)
        self._stats.delivered += 1

    async def _watch_disconnect(self, client: aiomqtt.Client) -> None:
        """Ends (raising aiomqtt's error) when the connection is lost; messages come by :meth:`_take`."""
        async for _ in client.messages:  # pragma: no cover - _take receives them instead
            pass

    def _reject(self, mqtt_topic: str, why: str) -> None:
        self._stats.rejected += 1
        n = self._stats.rejected
        if n & (n - 1) == 0:
            log.warning("dropped a message on %.120s: %s (%d so far)", mqtt_topic, why, n)

    async def add_subscription(self, pattern: str) -> None:
        if self.remote_topics is not None or pattern in self._patterns:
            return
        self._patterns.add(pattern)
        client = self._client
        if client is not None:
            try:
                await self._subscribe(client, pattern)  # a refusal is reported there
            except aiomqtt.MqttError as exc:  # renewed on reconnect
                log.info("subscribe %s deferred: %s", pattern, exc)

    async def remove_subscription(self, pattern: str) -> None:
        if self.remote_topics is not None or pattern not in self._patterns:
            return
        self._patterns.discard(pattern)
        client = self._client
        if client is not None:
            with contextlib.suppress(aiomqtt.MqttError):
                await client.unsubscribe(self.mqtt_topic(pattern))

    # ------------------------------------------------------------------ sending
    async def send(self, message: Message, qos: int = 0) -> None:
        """Queue ``message`` for the broker.

        While connected, a full queue makes the publisher wait (back-pressure, at most
        ``flush_timeout`` seconds); during an outage it never waits, the oldest is dropped.
        """
        if len(self._outbox) >= self.outage_buffer and self._client is not None and self._idle is not None:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(self.flush_timeout):
                    while len(self._outbox) >= self.outage_buffer and self._client is not None:
                        self._idle.clear()
                        await self._idle.wait()
        self._enqueue(message, qos)

    def send_nowait(self, message: Message, qos: int = 0) -> None:
        self._enqueue(message, qos)

    def _enqueue(self, message: Message, qos: int) -> None:
        topic = message.topic
        if self.forward_topics != ("#",) and not any(matches(p, topic) for p in self.forward_topics):
            return
        if topic not in self._qos_cache and (problem := topic_problem(self.mqtt_topic(topic))) is not None:
            # A broker drops the connection of a client that publishes on such a topic.
            self._stats.unsendable += 1
            n = self._stats.unsendable
            if n & (n - 1) == 0:
                log.warning("not sending an event on %.120r: %s (%d so far)", topic, problem, n)
            return
        q = max(qos, self.qos_for(topic))
        if len(self._outbox) >= self.outage_buffer:
            self._drop_one()
        self._outbox.append((self.mqtt_topic(topic), message.to_json(timings=True).encode(), q))
        if self._wake is not None:
            self._wake.set()

    def _drop_one(self) -> None:
        box = self._outbox
        for i in range(min(len(box), 256)):
            if box[i][2] == 0:
                del box[i]
                break
        else:
            box.popleft()
        self._stats.dropped += 1
        n = self._stats.dropped
        if n & (n - 1) == 0 or n % 1000 == 0:
            log.warning(
                "MQTT outgoing queue of %s full (%d messages, broker %s %s): %d events dropped so far",
                self.client_id,
                self.outage_buffer,
                self.url,
                "connected" if self._client else "unreachable",
                n,
            )
        if (n in (1, 10, 100) or n % 1000 == 0) and self._bus is not None:
            ev = OverflowEvent(subscriber=f"mqtt-outbox:{self.client_id}", dropped=n, policy="drop_oldest")
            self._bus.deliver(Message(ev.topic, ev, self._bus.clock.now(), 0, origin=f"{self.origin}#mqtt"))

    def _requeue_inflight(self) -> None:
        items = list(self._inflight.values())
        self._inflight.clear()
        if items:
            self._stats.requeued += len(items)
            self._outbox.extendleft(reversed(items))
            while len(self._outbox) > self.outage_buffer:
                self._drop_one()

    async def _publish_loop(self, client: aiomqtt.Client, broken: asyncio.Future[None]) -> None:
        assert self._wake is not None and self._idle is not None
        sem = asyncio.Semaphore(self.max_inflight)
        while True:
            while not self._outbox:
                if not self._inflight:
                    self._idle.set()
                self._wake.clear()
                await self._wake.wait()
            await sem.acquire()
            if not self._outbox:
                sem.release()
                continue
            item = self._outbox.popleft()
            if len(self._outbox) < self.outage_buffer:
                self._idle.set()  # wakes senders waiting for room (and stop(), which re-checks)
            task = asyncio.create_task(self._publish_one(client, item, sem, broken))
            self._inflight[task] = item

    async def _publish_one(
        self,
        client: aiomqtt.Client,
        item: tuple[str, bytes, int],
        sem: asyncio.Semaphore,
        broken: asyncio.Future[None],
    ) -> None:
        topic, payload, qos = item
        try:
            await client.publish(topic, payload, qos=qos, timeout=max(self.connect_timeout, 1.0))
        except aiomqtt.MqttError as exc:
            if not broken.done():
                log.info("publish on %s failed: %s", topic, exc)
                broken.set_result(None)
            return  # stays in _inflight: queued again for the next connection
        finally:
            sem.release()
        self._inflight.pop(asyncio.current_task(), None)  # type: ignore[arg-type]
        self._stats.published += 1
        if not self._outbox and not self._inflight and self._idle is not None:
            self._idle.set()

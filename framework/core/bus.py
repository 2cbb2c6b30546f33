"""The asyncio publish/subscribe event bus.

Publishers call :meth:`EventBus.publish` (or :meth:`EventBus.publish_nowait` from synchronous
code) with a typed :class:`~framework.core.events.Event`; the topic comes from the event. Subscribers
use MQTT-style patterns (``perception/+/gaze``, ``perception/#``) and either iterate a
:class:`Subscription` (``async for message in sub``) or register a handler with
:meth:`EventBus.on`, which the bus runs in a task of its own.

Guarantees:

* **Ordering** - each subscriber sees messages in publication order (per bus, hence per topic).
* **Isolation** - a handler that raises does not stop the bus or other subscribers: the error is
  logged and published as an :class:`~framework.core.events.ErrorEvent` on ``system/error``.
* **Bounded memory** - every subscription has a bounded queue (``maxsize``, default 1024) and an
  overflow policy:

  - ``drop_oldest`` (default): the oldest queued message is discarded; right for perception
    streams where the newest sample matters most;
  - ``drop_newest``: the incoming message is discarded;
  - ``block``: ``await bus.publish(...)`` waits until the subscriber has room (back-pressure);
    ``publish_nowait`` cannot wait and drops the incoming message instead.

  Dropped messages are counted (``Subscription.dropped``) and reported as an
  :class:`~framework.core.events.OverflowEvent` on ``system/overflow`` at the 1st, 10th, 100th, ...
  drop, never silently.
"""

from __future__ import annotations

import asyncio
import inspect
import logging
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable
from enum import StrEnum
from typing import Any

from framework.core.clock import Clock, WallClock
from framework.core.events import ErrorEvent, Event, Message, OverflowEvent
from framework.core.topics import matches, validate_pattern
from framework.core.transport import InProcessTransport, Transport

log = logging.getLogger("adaptive_hri.bus")

Handler = Callable[[Message], Awaitable[None] | None]


class OverflowPolicy(StrEnum):
    DROP_OLDEST = "drop_oldest"
    DROP_NEWEST = "drop_newest"
    BLOCK = "block"


class Subscription:
    """A bounded queue of messages whose topics match ``pattern``."""

    def __init__(self, bus: EventBus, pattern: str, name: str, maxsize: int, policy: OverflowPolicy) -> None:
        if maxsize < 1:
            raise ValueError("maxsize must be at least 1")
        self.bus = bus
        self.pattern = pattern
        self.name = name
        self.maxsize = maxsize
        self.policy = OverflowPolicy(policy)
        self.dropped = 0
        self.received = 0
        self.closed = False
        self._queue: deque[Message] = deque()
        self._getter: asyncio.Future[None] | None = None
        self._space: asyncio.Future[None] | None = None

    # -- producer side (called by the bus)
    def _offer(self, message: Message) -> bool:
        """Queue ``message``; False if it (or an older one) was dropped."""
        if self.closed:
            return True
        q = self._queue
        ok = True
        if len(q) >= self.maxsize:
            if self.policy is OverflowPolicy.DROP_OLDEST:
                q.popleft()
            else:
                self._drop()
                return False
            self._drop()
            ok = False
        q.append(message)
        self.received += 1
        g = self._getter
        if g is not None and not g.done():
            g.set_result(None)
        return ok

    def _drop(self) -> None:
        self.dropped += 1
        self.bus._overflowed(self)

    def _full(self) -> bool:
        return len(self._queue) >= self.maxsize

    async def _wait_space(self) -> None:
        while self._full() and not self.closed:
            loop = asyncio.get_running_loop()
            self._space = loop.create_future()
            await self._space

    # -- consumer side
    def __len__(self) -> int:
        return len(self._queue)

    def get_nowait(self) -> Message | None:
        """The next queued message, or None when the queue is empty."""
        if not self._queue:
            return None
        m = self._queue.popleft()
        s = self._space
        if s is not None and not s.done():
            s.set_result(None)
        return m

    async def get(self) -> Message:
        """Wait for the next message; raises :class:`asyncio.CancelledError` when closed."""
        while not self._queue:
            if self.closed:
                raise asyncio.CancelledError("subscription closed")
            self._getter = asyncio.get_running_loop().create_future()
            try:
                await self._getter
            finally:
                self._getter = None
        m = self._queue.popleft()
        s = self._space
        if s is not None and not s.done():
            s.set_result(None)
        return m

    def __aiter__(self) -> AsyncIterator[Message]:
        return self

    async def __anext__(self) -> Message:
        try:
            return await self.get()
        except asyncio.CancelledError:
            if self.closed:
                raise StopAsyncIteration from None
            raise

    def close(self) -> None:
        """Stop receiving; a waiting consumer is woken and its iteration ends."""
        self.bus.unsubscribe(self)

    def _close(self) -> None:
        self.closed = True
        for f in (self._getter, self._space):
            if f is not None and not f.done():
                f.set_result(None)


class EventBus:
    """Publish/subscribe on hierarchical topics; see the module docs for the guarantees."""

    def __init__(
        self, clock: Clock | None = None, transport: Transport | None = None, origin: str = "local"
    ) -> None:
        # Without an explicit clock, stamp messages with the running loop's time: under a
        # VirtualClock's loop that is virtual time, under asyncio.run it is wall time.
        self.clock: Clock = clock or WallClock()
        self.transport: Transport = transport or InProcessTransport()
        self.origin = origin
        self._subs: list[Subscription] = []
        self._routes: dict[str, tuple[Subscription, ...]] = {}
        self._seq = 0
        self._handler_tasks: dict[Subscription, asyncio.Task[None]] = {}
        self._started = False
        self._n_names = 0

    # -- lifecycle
    async def start(self) -> None:
        if not self._started:
            await self.transport.start(self)
            self._started = True
            for s in self._subs:
                await self.transport.add_subscription(s.pattern)

    async def stop(self) -> None:
        """Let handlers drain what is queued, then stop them and the transport."""
        for sub, task in list(self._handler_tasks.items()):
            for _ in range(1000):
                if not len(sub) or task.done():
                    break
                await asyncio.sleep(0)
            task.cancel()
        if self._handler_tasks:
            await asyncio.gather(*self._handler_tasks.values(), return_exceptions=True)
        self._handler_tasks.clear()
        if self._started:
            await self.transport.stop()
            self._started = False

    async def __aenter__(self) -> EventBus:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # -- subscribing
    def subscribe(
        self,
        pattern: str,
        *,
        name: str | None = None,
        maxsize: int = 1024,
        policy: OverflowPolicy | str = OverflowPolicy.DROP_OLDEST,
    ) -> Subscription:
        """A new :class:`Subscription` to every topic matching ``pattern``."""
        validate_pattern(pattern)
        self._n_names += 1
        sub = Subscription(
            self, pattern, name or f"sub{self._n_names}:{pattern}", maxsize, OverflowPolicy(policy)
        )
        self._subs.append(sub)
        self._routes.clear()
        if self._started:
            self._spawn(self.transport.add_subscription(pattern))
        return sub

    def on(
        self,
        pattern: str,
        handler: Handler,
        *,
        name: str | None = None,
        maxsize: int = 1024,
        policy: OverflowPolicy | str = OverflowPolicy.DROP_OLDEST,
    ) -> Subscription:
        """Run ``handler(message)`` (sync or async) for every matching message, in order."""
        hname = name or getattr(handler, "__qualname__", repr(handler))
        sub = self.subscribe(pattern, name=hname, maxsize=maxsize, policy=policy)
        task = asyncio.get_running_loop().create_task(
            self._run_handler(sub, handler), name=f"bus-handler:{hname}"
        )
        self._handler_tasks[sub] = task
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        if sub in self._subs:
            self._subs.remove(sub)
            self._routes.clear()
            if self._started and not any(s.pattern == sub.pattern for s in self._subs):
                self._spawn(self.transport.remove_subscription(sub.pattern))
        sub._close()
        task = self._handler_tasks.pop(sub, None)
        if task is not None and task is not _current_task():
            task.cancel()

    async def _run_handler(self, sub: Subscription, handler: Handler) -> None:
        is_async = inspect.iscoroutinefunction(handler) or inspect.iscoroutinefunction(type(handler).__call__)
        while True:
            message = await sub.get()
            try:
                result = handler(message)
                if is_async or inspect.isawaitable(result):
                    await result  # type: ignore[misc]
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # noqa: BLE001 - isolation is the point
                log.exception("subscriber %s failed on %s", sub.name, message.topic)
                if not isinstance(message.event, ErrorEvent):
                    self.publish_nowait(
                        ErrorEvent(
                            source=sub.name,
                            message=f"{type(exc).__name__}: {exc}",
                            topic_of_event=message.topic,
                        )
                    )

    # -- publishing
    def _route(self, topic: str) -> tuple[Subscription, ...]:
        subs = self._routes.get(topic)
        if subs is None:
            subs = tuple(s for s in self._subs if matches(s.pattern, topic))
            if len(self._routes) > 10_000:
                self._routes.clear()
            self._routes[topic] = subs
        return subs

    def _make(self, event: Event) -> Message:
        self._seq += 1
        return Message(event.topic, event, self.clock.now(), self._seq, self.origin)

    def publish_nowait(self, event: Event, qos: int = 0) -> Message:
        """Publish from synchronous code; never waits (``block`` subscribers drop instead)."""
        message = self._make(event)
        self._dispatch(message)
        if self._started:
            self.transport.send_nowait(message, qos)
        return message

    async def publish(self, event: Event, qos: int = 0) -> Message:
        """Publish; waits for room in ``block`` subscribers and for the transport to send."""
        message = self._make(event)
        for sub in self._route(message.topic):
            if sub.policy is OverflowPolicy.BLOCK and sub._full():
                await sub._wait_space()
        self._dispatch(message)
        if self._started:
            await self.transport.send(message, qos)
        return message

    def deliver(self, message: Message) -> None:
        """Hand a message received from a remote peer to local subscribers."""
        if message.origin == self.origin:
            return
        self._dispatch(message)

    def _dispatch(self, message: Message) -> None:
        for sub in self._route(message.topic):
            sub._offer(message)

    def _overflowed(self, sub: Subscription) -> None:
        n = sub.dropped
        if n & (n - 1) == 0 or n % 1000 == 0:  # 1, 2, 4, 8, ... and every 1000th
            log.warning("subscriber %s overflowed: %d messages dropped (%s)", sub.name, n, sub.policy.value)
        if n in (1, 10, 100) or n % 1000 == 0:
            ev = OverflowEvent(subscriber=sub.name, dropped=n, policy=sub.policy.value)
            if not matches(sub.pattern, ev.topic):
                self._dispatch(self._make(ev))

    # -- helpers
    def _spawn(self, coro: Any) -> None:
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            coro.close()
            return
        task = loop.create_task(coro)
        task.add_done_callback(_log_task_error)

    def stats(self) -> dict[str, Any]:
        """Per-subscriber counters: received, dropped, queued."""
        return {
            s.name: {"pattern": s.pattern, "received": s.received, "dropped": s.dropped, "queued": len(s)}
            for s in self._subs
        }


def _current_task() -> asyncio.Task[Any] | None:
    try:
        return asyncio.current_task()
    except RuntimeError:
        return None


def _log_task_error(task: asyncio.Task[Any]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.error("bus transport task failed: %s", task.exception())

"""Clocks: every wait and timeout in the framework goes through one.

* :class:`VirtualClock` - discrete-event simulation time. The event loop never sleeps: when no
  task is ready, virtual time jumps straight to the next timer. A 12-question interview with
  minutes of simulated speech runs in milliseconds of wall time, deterministically.
* :class:`WallClock` - real time (``--realtime``), optionally sped up by a factor, for real
  robots and for runs that talk to other processes.

Code never calls :func:`asyncio.sleep` or :func:`asyncio.timeout` directly; it calls
``clock.sleep`` / ``clock.timeout`` so that the same planner runs in both kinds of time.
CPU-heavy work goes through :meth:`Clock.run_blocking`: inline (deterministic, zero virtual
time) under a virtual clock, in a worker thread (the loop keeps running) under a wall clock.
"""

from __future__ import annotations

import asyncio
import selectors
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

T = TypeVar("T")


class Clock(ABC):
    """Source of time and of waiting for a running event loop."""

    virtual: bool = False

    @abstractmethod
    def now(self) -> float:
        """Seconds since the clock's run started (virtual or wall seconds)."""

    @abstractmethod
    async def sleep(self, seconds: float) -> None:
        """Wait ``seconds`` of this clock's time."""

    @abstractmethod
    def timeout(self, seconds: float | None) -> asyncio.Timeout:
        """An ``async with`` block that raises :class:`TimeoutError` after ``seconds``."""

    @abstractmethod
    def run(self, main: Coroutine[Any, Any, T]) -> T:
        """Run ``main`` to completion on a fresh event loop in this clock's time."""

    async def wait_for(self, aw: Coroutine[Any, Any, T] | asyncio.Future[T], seconds: float | None) -> T:
        """Await ``aw``; raise :class:`TimeoutError` after ``seconds`` of clock time."""
        async with self.timeout(seconds):
            return await aw

    async def run_blocking(self, fn: Callable[..., T], *args: Any) -> T:
        """Run CPU-heavy ``fn(*args)`` without freezing the robot (see module docs)."""
        return await asyncio.get_running_loop().run_in_executor(None, fn, *args)


class _VirtualSelector:
    """Wraps the loop's selector: when nothing is ready, advance virtual time, don't block."""

    def __init__(self, inner: selectors.BaseSelector, clock: VirtualClock) -> None:
        self._inner = inner
        self._clock = clock

    def select(self, timeout: float | None = None) -> list[Any]:
        if timeout is None:
            return self._inner.select(None)  # nothing scheduled: only real I/O can wake us
        events = self._inner.select(0)
        if not events and timeout > 0:
            self._clock._time += timeout
        return events

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


class VirtualClock(Clock):
    """Discrete-event time: waits cost no wall time and runs are deterministic."""

    virtual = True

    def __init__(self, start: float = 0.0) -> None:
        self._time = float(start)
        self._start = float(start)

    def now(self) -> float:
        return self._time - self._start

    def _loop_time(self) -> float:
        return self._time

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))

    def timeout(self, seconds: float | None) -> asyncio.Timeout:
        return asyncio.timeout(None if seconds is None else max(0.0, seconds))

    def make_loop(self) -> asyncio.AbstractEventLoop:
        """A new selector event loop whose time is this clock's virtual time."""
        loop = asyncio.SelectorEventLoop()
        loop.time = self._loop_time  # type: ignore[method-assign]
        loop._selector = _VirtualSelector(loop._selector, self)  # type: ignore[attr-defined]
        return loop

    def run(self, main: Coroutine[Any, Any, T]) -> T:
        loop = self.make_loop()
        try:
            asyncio.set_event_loop(loop)
            return loop.run_until_complete(main)
        finally:
            try:
                _cancel_all(loop)
                loop.run_until_complete(loop.shutdown_asyncgens())
            finally:
                asyncio.set_event_loop(None)
                loop.close()

    async def run_blocking(self, fn: Callable[..., T], *args: Any) -> T:
        return fn(*args)


class WallClock(Clock):
    """Real time, optionally accelerated: ``speed=10`` makes a simulated second last 0.1 s."""

    def __init__(self, speed: float = 1.0) -> None:
        if speed <= 0:
            raise ValueError("clock speed must be positive")
        self.speed = float(speed)
        self._t0: float | None = None

    def _loop_now(self) -> float:
        try:
            return asyncio.get_running_loop().time()
        except RuntimeError:
            return time.monotonic()

    def now(self) -> float:
        t = self._loop_now()
        if self._t0 is None:
            self._t0 = t
        return (t - self._t0) * self.speed

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds) / self.speed)

    def timeout(self, seconds: float | None) -> asyncio.Timeout:
        return asyncio.timeout(None if seconds is None else max(0.0, seconds) / self.speed)

    def run(self, main: Coroutine[Any, Any, T]) -> T:
        async def _wrapped() -> T:
            self._t0 = asyncio.get_running_loop().time()
            return await main

        return asyncio.run(_wrapped())


def _cancel_all(loop: asyncio.AbstractEventLoop) -> None:
    tasks = [t for t in asyncio.all_tasks(loop) if not t.done()]
    for t in tasks:
        t.cancel()
    if tasks:
        loop.run_until_complete(asyncio.gather(*tasks, return_exceptions=True))

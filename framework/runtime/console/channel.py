"""One browser's outgoing stream: a bounded queue that never makes the producer wait.

The producer (:meth:`ConsoleServer.publish`, on the host's event loop) only ever calls
:meth:`ClientChannel.offer`, which appends to a deque and wakes the client's sender task; it
never awaits. The sender task drains the queue into WebSocket messages (batches of frames) and
is the only one that waits for the network. When a browser is slow or gone:

* consecutive frames that only replace the perceived state are coalesced (the newest wins);
* when the queue is full, everything queued is dropped and counted (``dropped``), and the
  next message to that browser is a fresh **snapshot** of the whole state (``resync``), so the
  page is consistent again instead of silently missing a decision;
* under a virtual clock (``min_interval_s`` > 0, *snapshot mode*) no frames are queued: the
  browser gets a snapshot of the state at most every ``min_interval_s`` wall seconds (and a
  last one on :meth:`flush`, at the end of the stream). Such a run makes thousands of events
  per wall second; nobody can follow them one by one, and a message per event would cost the
  run more than the page could show;
* a send that takes longer than ``send_timeout_s`` closes the connection (the page
  reconnects and gets a snapshot); None: no timeout (a virtual-clock host, whose loop time is
  simulated).

Memory per browser is bounded by ``maxsize`` frames plus the small direct-message queue (acks,
errors, hello).

Everything sent is strict JSON (:class:`JsonEncoder`): one NaN or infinite number somewhere in
the state (a model's score, a bad parameter) is sent as ``null`` and counted, never an error
that would close every browser's connection.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from framework.core.finite import finite_or_none

if TYPE_CHECKING:
    from starlette.websockets import WebSocket

log = logging.getLogger("adaptive_hri.console")

#: Frames sent in one WebSocket message at most.
MAX_BATCH = 256
#: Direct messages (hello, acks, errors) queued per browser at most.
MAX_DIRECT = 64


class JsonEncoder:
    """Strict JSON text for the browser that never fails on a number: NaN and infinities
    become ``null`` and are counted in :attr:`nonfinite`."""

    def __init__(self) -> None:
        self.nonfinite = 0

    def dumps(self, obj: Any) -> str:
        try:
            return _dumps(obj)
        except ValueError:  # "Out of range float values are not JSON compliant"
            clean, n = finite_or_none(obj)
            self.nonfinite += n
            return _dumps(clean)


def _dumps(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), ensure_ascii=False, allow_nan=False, default=str)


class Frame:
    """The ops of one published envelope (or of one control change), JSON-encoded once."""

    __slots__ = ("k", "t", "events", "ops", "coalesce", "_json")

    def __init__(self, k: int, t: float, events: int, ops: list[tuple[str, Any]], coalesce: str = "") -> None:
        self.k = k
        self.t = t
        self.events = events
        self.ops = ops
        self.coalesce = coalesce
        self._json: str | None = None

    def json(self, encoder: JsonEncoder) -> str:
        if self._json is None:
            self._json = encoder.dumps({"k": self.k, "t": self.t, "ev": self.events, "ops": self.ops})
        return self._json


class ClientChannel:
    """The outgoing side of one browser connection (see the module docs)."""

    def __init__(
        self,
        number: int,
        maxsize: int,
        send_timeout_s: float | None,
        min_interval_s: float = 0.0,
        encoder: JsonEncoder | None = None,
    ) -> None:
        if maxsize < 1:
            raise ValueError("client queue size must be at least 1")
        self.number = number
        self.id = f"c{number}"
        #: Shared by the browsers of one console (it counts the non-finite numbers sent as null).
        self.encoder = encoder or JsonEncoder()
        self.name = ""
        self.maxsize = maxsize
        self.send_timeout_s = send_timeout_s
        #: Frames are sent at most this often (wall seconds); see :meth:`flush`.
        self.min_interval_s = min_interval_s
        self._last_send = 0.0
        self._stale = False
        self.dropped = 0
        self.resyncs = 0
        self.coalesced = 0
        self.sent_frames = 0
        self.sent_messages = 0
        self.resync = True  # the first thing a browser gets (after hello) is a snapshot
        self.closed = False
        self._frames: deque[Frame] = deque()
        self._direct: deque[str] = deque()
        self._wake = asyncio.Event()
        self._sending = False

    @property
    def label(self) -> str:
        """How the operator is named in events and on other pages: ``alice#3`` or ``#3``."""
        return f"{self.name}#{self.number}" if self.name else f"#{self.number}"

    @property
    def queued(self) -> int:
        return len(self._frames)

    @property
    def busy(self) -> bool:
        """Something is still to be sent (or being sent) to this browser."""
        return not self.closed and bool(self._direct or self.resync or self._frames or self._sending)

    # ------------------------------------------------------------------ producer side
    def offer(self, frame: Frame) -> None:
        """Queue ``frame``; never waits. Drops and schedules a resync when the queue is full."""
        if self.closed or self.resync:
            return  # a pending snapshot will include this frame's effect
        if self.min_interval_s:  # snapshot mode (virtual clock): the state, at most this often
            self._stale = True
            if time.monotonic() - self._last_send >= self.min_interval_s:
                self.resync = True
                self._wake.set()
            self.coalesced += 1
            return
        q = self._frames
        if frame.coalesce and q and q[-1].coalesce == frame.coalesce:
            q[-1] = frame
            self.coalesced += 1
            return
        if len(q) >= self.maxsize:
            self.dropped += len(q) + 1
            self.resyncs += 1
            q.clear()
            self.resync = True
        else:
            q.append(frame)
        self._wake.set()

    def send_direct(self, message: dict[str, Any]) -> None:
        """Queue a message for this browser only (ahead of the frames)."""
        if self.closed:
            return
        if len(self._direct) >= MAX_DIRECT:
            self._direct.popleft()
        self._direct.append(self.encoder.dumps(message))
        self._wake.set()

    def flush(self) -> None:
        """In snapshot mode: send the state now if it changed since the last snapshot."""
        if self._stale and not self.closed:
            self.resync = True
            self._wake.set()

    def close(self) -> None:
        self.closed = True
        self._frames.clear()
        self._wake.set()

    # ------------------------------------------------------------------ sender task
    async def run(self, websocket: WebSocket, snapshot: Callable[[ClientChannel], dict[str, Any]]) -> None:
        """Send until the connection closes; ``snapshot(channel)`` builds a resync message."""
        try:
            while not self.closed:
                await self._wake.wait()
                self._wake.clear()
                while not self.closed:
                    if self._direct:
                        await self._send(websocket, self._direct.popleft())
                    elif self.resync:
                        self.resync = self._stale = False
                        msg = {
                            "type": "snapshot",
                            "dropped": self.dropped,
                            "resyncs": self.resyncs,
                            **snapshot(self),
                        }
                        await self._send(websocket, self.encoder.dumps(msg))
                    elif self._frames:
                        n = min(len(self._frames), MAX_BATCH)
                        frames = [self._frames.popleft() for _ in range(n)]
                        text = (
                            f'{{"type":"frames","dropped":{self.dropped},"resyncs":{self.resyncs},'
                            f'"frames":[{",".join(f.json(self.encoder) for f in frames)}]}}'
                        )
                        await self._send(websocket, text)
                        self.sent_frames += n
                    else:
                        break
        except TimeoutError:
            log.warning(
                "console: browser %s did not take a message within %s s; closing it",
                self.label,
                self.send_timeout_s,
            )
            self.closed = True
            with contextlib.suppress(Exception):
                async with asyncio.timeout(1.0):
                    await websocket.close(code=1013, reason="too slow")
        except Exception as exc:  # noqa: BLE001 - a broken connection ends this browser only
            log.debug("console: sender of %s stopped: %s", self.label, exc)
            self.closed = True

    async def _send(self, websocket: WebSocket, text: str) -> None:
        self._sending = True
        try:
            async with asyncio.timeout(self.send_timeout_s):
                await websocket.send_text(text)
        finally:
            self._sending = False
        self.sent_messages += 1
        self._last_send = time.monotonic()

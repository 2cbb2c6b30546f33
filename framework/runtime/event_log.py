"""The JSON Lines event log: every bus event of a run, one envelope per line.

Each line is exactly :meth:`framework.core.events.Message.to_json` (sorted keys, no spaces) with
the event's clock time ``t`` (virtual seconds in simulation), so two runs with the same seed
under the virtual clock produce byte-identical logs. Wall-clock measurements (a decision's
``compute_ms``, an adaptation's ``compute_s``: :attr:`~framework.core.events.Event.WALL_CLOCK`)
differ from run to run and are written only with ``timings=True`` (``hri run --log-timings``).

:class:`EventLogWriter` subscribes to ``#``; it flushes at every round boundary and activity
end, at least every :data:`FLUSH_S` seconds of wall time while events arrive, and when the run
ends (also on Ctrl-C), so a run killed at any moment leaves a log complete up to its last round.
:func:`read_log` validates a log and reports the first broken lines as ``FILE:LINE: message``.
"""

from __future__ import annotations

import asyncio
import io
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from framework.core.errors import HriError
from framework.core.events import ErrorEvent, EventError, Message
from framework.core.finite import has_non_finite

if TYPE_CHECKING:
    from framework.core.bus import EventBus, Subscription

#: A log subscriber must not lose events: its queue is large (the bus reports any overflow).
LOG_QUEUE_SIZE = 1_000_000
#: Longest time (wall seconds) a written event waits in the buffer before it reaches the file.
FLUSH_S = 1.0
#: Events after which the log is flushed at once (a round or a talk is complete).
FLUSH_AFTER = frozenset({"RoundEnded", "FeedbackScored", "ActivityFinished", "ModelAdapted"})
#: At most this many problems are reported for one broken log.
MAX_REPORTED_PROBLEMS = 20


class EventLogError(HriError):
    """A log file that cannot be read; ``str()`` has one ``FILE:LINE: message`` per problem."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        super().__init__("\n".join(problems))


class EventLogWriter:
    """Writes every message it is given as one JSON line; use :meth:`attach` to follow a bus."""

    def __init__(self, path: Path | str, *, timings: bool = False) -> None:
        self.path = Path(path)
        self.timings = timings
        self._flushed = time.monotonic()
        self._timer: asyncio.TimerHandle | None = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: io.TextIOWrapper | None = open(  # noqa: SIM115 - closed in close()
                self.path, "w", encoding="utf-8", newline="\n", buffering=1 << 16
            )
        except OSError as exc:
            raise HriError(f"{self.path}: cannot write the event log: {exc.strerror}") from None
        self.count = 0
        #: Events written as an ErrorEvent because they held a NaN or infinite number.
        self.refused = 0
        self._sub: Subscription | None = None

    def attach(self, bus: EventBus) -> Subscription:
        """Subscribe to every topic (``#``) of ``bus``."""
        self._sub = bus.on("#", self.write, name="event-log", maxsize=LOG_QUEUE_SIZE)
        return self._sub

    def write(self, message: Message) -> None:
        f = self._file
        if f is not None:
            try:
                line = message.to_json(timings=self.timings, strict=True)
            except ValueError:  # a NaN or infinite number: the log stays strict JSON
                line = self._refused(message).to_json(timings=self.timings)
            f.write(line)
            f.write("\n")
            self.count += 1
            now = time.monotonic()
            if type(message.event).__name__ in FLUSH_AFTER or now - self._flushed >= FLUSH_S:
                self.flush()
            elif self._timer is None:
                self._flush_later()

    def _refused(self, message: Message) -> Message:
        """The :class:`ErrorEvent` written in place of an event with a non-finite number (same
        time, sequence number and origin), naming the event and its non-finite fields."""
        self.refused += 1
        data = message.to_dict(timings=self.timings)["data"]
        fields = [k for k, v in sorted(data.items()) if has_non_finite(v)]
        text = (
            f"{message.event.type_name()} not logged: {', '.join(fields) or 'a field'} "
            "not a finite number (NaN or infinity; the event log is strict JSON)"
        )
        error = ErrorEvent(source="event-log", message=text, topic_of_event=message.topic)
        return Message(ErrorEvent.TOPIC, error, message.time, message.seq, message.origin)

    def _flush_later(self) -> None:
        """Flush after :data:`FLUSH_S` even if nothing else arrives (needs a running loop)."""
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            return
        self._timer = loop.call_later(FLUSH_S, self.flush)

    def flush(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if self._file is not None:
            self._file.flush()
        self._flushed = time.monotonic()

    def close(self) -> None:
        """Flush and close (idempotent); queued messages are written by the bus's drain first."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        f, self._file = self._file, None
        if f is not None:
            f.flush()
            f.close()

    def __enter__(self) -> EventLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _where(path: Path, lineno: int, exc: EventError) -> str:
    """``FILE:LINE`` of a broken log line, ``FILE:LINE:COL`` for a JSON syntax error."""
    return f"{path}:{lineno}:{exc.col}" if exc.col else f"{path}:{lineno}"


def iter_log(path: Path | str) -> Iterator[tuple[int, Message]]:
    """``(line_number, message)`` for every line of a log; raises :class:`EventLogError` on the
    first broken line (use :func:`read_log` to collect several problems)."""
    p = Path(path)
    try:
        f = open(p, encoding="utf-8")  # noqa: SIM115
    except OSError as exc:
        raise HriError(f"{p}: cannot read the event log: {exc.strerror}") from None
    with f:
        for lineno, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                yield lineno, Message.from_json(line)
            except EventError as exc:
                raise EventLogError([f"{_where(p, lineno, exc)}: {exc}"]) from None


def read_log(path: Path | str) -> list[Message]:
    """All messages of a log, validated. Raises :class:`EventLogError` listing the broken lines
    (``FILE:LINE: message``, at most :data:`MAX_REPORTED_PROBLEMS`)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise HriError(f"{p}: cannot read the event log: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise EventLogError([f"{p}:1: not a UTF-8 text file ({exc.reason})"]) from None
    messages: list[Message] = []
    problems: list[str] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            messages.append(Message.from_json(line))
        except EventError as exc:
            problems.append(f"{_where(p, lineno, exc)}: {exc}")
            if len(problems) >= MAX_REPORTED_PROBLEMS:
                problems.append(f"{p}: (more problems not shown)")
                break
    if problems:
        raise EventLogError(problems)
    if not messages:
        raise EventLogError([f"{p}:1: the event log is empty"])
    return messages

"""A recorded run for ``hri console LOG``: the log, its timeline, and a cursor per browser.

:class:`ReplayLog` reads a JSON Lines event log with :func:`~framework.runtime.event_log.read_log`
(a broken line is reported as ``FILE:LINE: message``, like ``hri replay`` does).
:class:`ReplayCursor` is one browser's position: :meth:`ReplayCursor.seek` folds the messages up
to a time into a :class:`~framework.runtime.console.state.ConsoleState` (forward from where it
is, or from the start when going back), and the page shows that state - what a browser would
have shown at that moment of the run.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from framework.core.events import (
    ActivityStarted,
    DecisionMade,
    Event,
    Message,
    ModelAdapted,
    OperatorCommand,
    OperatorDecision,
    StepStarted,
)
from framework.runtime.console.config import StateLimits
from framework.runtime.console.script_tree import flat_tree
from framework.runtime.console.state import ConsoleState
from framework.runtime.event_log import read_log

#: Timeline marks (talks, decisions, operator commands, adaptations) sent to the page at most.
MAX_MARKS = 3000


@dataclass(frozen=True)
class ReplayLog:
    """The messages of a recorded run, in log order, with their (monotone) times."""

    path: str
    messages: tuple[Message, ...]
    times: tuple[float, ...]

    @classmethod
    def from_messages(cls, messages: Sequence[Message], path: str = "") -> ReplayLog:
        times: list[float] = []
        last = 0.0
        for m in messages:
            last = max(last, m.time)  # monotone even if a clock stepped back
            times.append(last)
        return cls(path=path, messages=tuple(messages), times=tuple(times))

    @classmethod
    def load(cls, path: Path | str) -> ReplayLog:
        """Read ``path`` (:class:`~framework.runtime.event_log.EventLogError` if it is broken)."""
        return cls.from_messages(read_log(path), str(path))

    @property
    def start(self) -> float:
        return self.times[0] if self.times else 0.0

    @property
    def end(self) -> float:
        return self.times[-1] if self.times else 0.0

    def _events(self, kind: type[Event]) -> Iterator[Any]:
        return (m.event for m in self.messages if isinstance(m.event, kind))

    def script_file(self) -> str:
        """The script of the first talk (``ActivityStarted.file``), '' if the log has none."""
        return next((ev.file for ev in self._events(ActivityStarted)), "")

    def flat_tree(self) -> dict[str, Any]:
        """The distinct steps of the log (when its script is not at hand)."""
        steps = [(ev.kind, ev.line, ev.detail) for ev in self._events(StepStarted)]
        name = next((ev.name for ev in self._events(ActivityStarted)), "")
        return flat_tree(steps, name=name, file=self.script_file())

    def timeline(self) -> dict[str, Any]:
        """What the slider shows: the time range and marks for talks, decisions, operator events."""
        marks: list[dict[str, Any]] = []
        for m, t in zip(self.messages, self.times, strict=True):
            ev = m.event
            if isinstance(ev, ActivityStarted):
                marks.append({"t": t, "kind": "talk", "label": f"talk {ev.talk + 1}"})
            elif isinstance(ev, DecisionMade):
                marks.append({"t": t, "kind": "decision", "label": f"round {ev.round}: {ev.action}"})
            elif isinstance(ev, OperatorCommand):
                marks.append({"t": t, "kind": "operator", "label": f"{ev.operator}: {ev.command}"})
            elif isinstance(ev, OperatorDecision) and ev.verdict != "auto":
                marks.append({"t": t, "kind": "operator", "label": f"{ev.verdict}: {ev.action}"})
            elif isinstance(ev, ModelAdapted):
                marks.append({"t": t, "kind": "adaptation", "label": f"adapted after talk {ev.talk + 1}"})
            if len(marks) >= MAX_MARKS:
                break
        return {
            "start": self.start,
            "end": self.end,
            "events": len(self.messages),
            "path": self.path,
            "marks": marks,
        }


class ReplayCursor:
    """One browser's position in a :class:`ReplayLog` and the state there."""

    def __init__(
        self, log: ReplayLog, tree: Mapping[str, Any] | None, limits: StateLimits | None = None
    ) -> None:
        self.log = log
        self.tree = tree
        self.limits = limits
        self.state = ConsoleState(tree, limits)
        self.index = 0
        self.t = log.start

    def seek(self, t: float) -> None:
        """Show the state after every event at or before ``t`` (clamped to the log)."""
        t = min(max(t, self.log.start), self.log.end)
        target = bisect.bisect_right(self.log.times, t)
        if target < self.index:
            self.state = ConsoleState(self.tree, self.limits)
            self.index = 0
        apply = self.state.apply
        for m in self.log.messages[self.index : target]:
            apply(m)
        self.index = target
        self.t = t

    def position(self) -> dict[str, Any]:
        return {"t": self.t, "index": self.index, "events": len(self.log.messages)}

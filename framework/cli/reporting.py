"""The command line's :class:`~framework.core.reporter.Reporter`: rich progress on a terminal.

On a terminal a task is a live rich progress bar (a spinner when its length is unknown) and a
message a line; off a terminal (a file, a pipe) messages are plain lines and tasks show nothing
(no bars, no control codes: :mod:`framework.cli.console`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from framework.cli.console import make_console
from framework.core.reporter import Task

if TYPE_CHECKING:
    from rich.console import Console


class _Bar:
    def __init__(self, progress: Any, task: Any) -> None:
        self._progress, self._task = progress, task

    def advance(self, n: int = 1) -> None:
        self._progress.advance(self._task, n)


class _Count:
    def __init__(self) -> None:
        self.done = 0

    def advance(self, n: int = 1) -> None:
        self.done += n


class RichReporter:
    """Messages and progress on stderr (see the module docs)."""

    def __init__(self, console: Console | None = None, *, enabled: bool = True) -> None:
        self.console = console or make_console(stderr=True)
        self.enabled = enabled

    def message(self, text: str) -> None:
        if self.enabled:
            self.console.print(text, highlight=False)

    @contextmanager
    def task(self, description: str, total: int | None = None, completed: int = 0) -> Iterator[Task]:
        if not self.enabled or not self.console.is_terminal:
            yield _Count()
            return
        from rich.progress import (  # heavy: rich, only to show progress
            BarColumn,
            MofNCompleteColumn,
            Progress,
            SpinnerColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        columns: list[Any] = (
            [
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
            ]
            if total is not None
            else [SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn()]
        )
        with Progress(*columns, console=self.console, transient=False) as progress:
            yield _Bar(progress, progress.add_task(description, total=total, completed=completed))

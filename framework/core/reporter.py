"""How long work tells the user what it is doing, without the library printing anything.

Library code (dataset generation, training, the first-run model bootstrap, the experiments)
takes a :class:`Reporter` and reports through it: one-line messages and tasks with progress. The
command line implements it with rich (:mod:`framework.cli.reporting`: bars on a terminal, plain
lines otherwise); the default, :data:`SILENT`, shows nothing, so the library is quiet in tests,
notebooks and services unless a caller asks for more.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from typing import Protocol


class Task(Protocol):
    """One running task of a :class:`Reporter`."""

    def advance(self, n: int = 1) -> None:
        """``n`` more units of the task are done."""


class Reporter(Protocol):
    """Where library code reports messages and progress (see the module docs)."""

    def message(self, text: str) -> None:
        """A one-line message to the user (what is happening, where a file went)."""

    def task(
        self, description: str, total: int | None = None, completed: int = 0
    ) -> AbstractContextManager[Task]:
        """A task of ``total`` units (None: of unknown length), ``completed`` of them done."""


class _NoTask:
    def advance(self, n: int = 1) -> None:
        return None


class SilentReporter:
    """Reports nothing (the library's default)."""

    def message(self, text: str) -> None:
        return None

    @contextmanager
    def task(self, description: str, total: int | None = None, completed: int = 0) -> Iterator[Task]:
        yield _NoTask()


#: The default reporter of every library function: silent.
SILENT: Reporter = SilentReporter()

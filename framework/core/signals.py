"""Stop signals (SIGINT, SIGTERM), handled in one place for every command.

Three situations, three helpers:

* synchronous code (start-up, ``hri generate``, ``hri reproduce``, building the default model):
  :func:`stop_signals_raise` makes both signals raise :class:`Interrupted` in the main thread,
  so every ``finally`` runs - worker pools are stopped, locks released, partial outputs kept
  for a resume - and the CLI prints one line and exits 130 (SIGINT) or 143 (SIGTERM);
* an asyncio loop (a session, the decision service, the perception pipeline):
  :func:`on_stop_signal` calls a callback on the first signal (stop cleanly: the talk ends as
  ``cancelled``, the service answers what it has and prints its counters); the handlers are
  then removed, so a second signal falls back to :func:`stop_signals_raise` and interrupts hard;
* a main thread that only waits while other threads do the work (``hri robot serve``: libqi's
  threads serve the stand-in robot): :func:`record_stop_signals` appends each signal to a list
  that the waiting loop polls, and does nothing else, so the handler never takes a lock that the
  interrupted code may hold.

Worker processes never handle these signals: they die with their parent
(:mod:`framework.core.workers`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # only for annotations: `hri --help` does not import asyncio
    import asyncio

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """A stop signal while ``hri`` runs. A subclass, so that every ``except KeyboardInterrupt``
    still handles it, but not KeyboardInterrupt itself: CPython remembers a KeyboardInterrupt that
    escaped code run by C (e.g. an extension module's import during start-up) and then ends the
    process with SIGINT instead of our exit code, even though we handled it."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        """The shell's convention: 128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


#: logging's ``os.register_at_fork`` callbacks (Python 3.11 and 3.12; 3.13 renamed them).
#: An exception raised in an at-fork callback is printed as "Exception ignored" and dropped, and
#: these run in the parent right after every fork (a worker pool starting): a stop signal landing
#: there would be lost, and the run would go on.
_FORK_HOOKS = frozenset({"_acquireLock", "_releaseLock"})


def _in_fork_hook(frame: FrameType | None) -> bool:
    while frame is not None:
        code = frame.f_code
        if code.co_name in _FORK_HOOKS and code.co_filename.endswith(os.path.join("logging", "__init__.py")):
            return True
        frame = frame.f_back
    return False


def _raise(signum: int, frame: FrameType | None) -> None:
    if _in_fork_hook(frame):
        # raised here it would be ignored: deliver the same signal again a moment later
        redeliver = threading.Timer(0.05, os.kill, (os.getpid(), signum))
        redeliver.daemon = True
        redeliver.start()
        return
    raise Interrupted(signum)


def _is_default(sig: signal.Signals) -> bool:
    handler = signal.getsignal(sig)
    return handler is signal.default_int_handler or handler == signal.SIG_DFL


@contextlib.contextmanager
def stop_signals_raise() -> Iterator[None]:
    """While inside: SIGINT and SIGTERM raise :class:`Interrupted` (main thread only; signals
    someone else already handles are left alone). The previous handlers come back on exit."""
    previous: dict[signal.Signals, object] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            if _is_default(sig):
                previous[sig] = signal.signal(sig, _raise)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]


def record_stop_signals(stopped: list[int]) -> Callable[[], None]:
    """From now on SIGINT and SIGTERM only append their number to ``stopped`` (main thread only:
    elsewhere nothing is installed). Returns the function that puts the previous handlers back."""
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            previous[sig] = signal.signal(sig, lambda signum, _frame: stopped.append(signum))

    def restore() -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    return restore


@contextlib.contextmanager
def on_stop_signal(
    loop: asyncio.AbstractEventLoop, callback: Callable[[int], object], *, once: bool = True
) -> Iterator[list[signal.Signals]]:
    """While inside: the first SIGINT or SIGTERM calls ``callback(signum)`` on ``loop``; with
    ``once`` the handlers are removed before the call, so a second signal interrupts hard.
    Yields the signals handled (none where the loop cannot handle signals: not the main thread,
    Windows)."""
    installed: list[signal.Signals] = []

    def remove() -> None:
        for sig in installed:
            with contextlib.suppress(Exception):
                loop.remove_signal_handler(sig)

    def handle(signum: int) -> None:
        if once:
            remove()
        callback(signum)

    if sys.platform != "win32":
        for sig in STOP_SIGNALS:
            try:
                loop.add_signal_handler(sig, handle, int(sig))
                installed.append(sig)
            except (ValueError, RuntimeError, NotImplementedError):  # not the main thread
                pass
    try:
        yield installed
    finally:
        remove()

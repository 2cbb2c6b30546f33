"""Exclusive file locks that die with their holder.

:func:`file_lock` takes an ``fcntl.flock`` lock on a lock file: the kernel releases it when the
holding process ends, however it ends (``kill -9`` included), so a lock can never outlive its
holder. The lock's file descriptor is closed in every forked child
(``os.register_at_fork``): a worker process of the holder never keeps the lock alive, and
workers die with their parent anyway (:mod:`framework.core.workers`). The holder removes the
lock file when it is done; a waiter that locked a file removed meanwhile locks the new one
instead, so no empty lock files are left behind. Outside POSIX only atomic renames protect
outputs.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path

#: File descriptors of the locks this process holds (closed in forked children).
_HELD: set[int] = set()


def _close_held_in_child() -> None:
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_held_in_child)


@contextlib.contextmanager
def file_lock(
    path: str | Path, *, wait: bool = True, on_wait: Callable[[], None] | None = None
) -> Iterator[bool]:
    """Hold an exclusive lock on ``path`` while inside; yields True. With ``wait=False`` yields
    False at once (without the lock) when another process holds it; otherwise ``on_wait`` is
    called once before blocking (e.g. to say who we wait for)."""
    try:
        import fcntl  # optional: POSIX only
    except ImportError:  # pragma: no cover - not POSIX: atomic renames only
        yield True
        return
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    told = False
    while True:
        fd = os.open(p, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if not wait:
                os.close(fd)
                yield False
                return
            if on_wait is not None and not told:
                told = True
                on_wait()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except BaseException:
                os.close(fd)
                raise
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(p))
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder before us removed this file: lock the current one
    _HELD.add(fd)
    try:
        yield True
    finally:
        with contextlib.suppress(OSError):
            p.unlink()
        _HELD.discard(fd)
        os.close(fd)

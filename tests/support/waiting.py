"""Wall-clock test bodies: run a coroutine on the wall clock, and wait (in it) for a condition
with a deadline instead of sleeping for a fixed time."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from framework.core.clock import WallClock


def wall(coro: Any) -> Any:
    return WallClock().run(coro)


async def wait_until(cond: Callable[[], object], timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.01)

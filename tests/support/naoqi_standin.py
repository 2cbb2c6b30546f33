"""The stand-in Pepper over real libqi on loopback, and a connected NaoqiRobot, for the NAOqi tests.

Import it from tests (``from tests.support.naoqi_standin import ...``); the ``standin`` fixture is
in tests/framework/robots/naoqi/conftest.py. Importing it skips the importing test module where
``qi`` has no wheel (anything but Linux x86_64 CPython 3.8-3.12); where a wheel exists but ``qi``
is not installed it fails loudly, naming the install command, so that a CI run never skips these
tests silently.

Tests never sleep for a fixed time to let something happen: they wait on events (bus messages,
recorded calls, lines of a subprocess) with generous deadlines, so a loaded machine makes them
slower, not flaky. Every wait is bounded (``asyncio.wait_for``, subprocess timeouts,
pytest-timeout).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import select
import signal
import subprocess
import time
from collections.abc import Awaitable, Callable, Coroutine, Iterator
from dataclasses import dataclass, field
from typing import IO, Any, TypeVar

import pytest

from framework.robots.naoqi.bridge import QI_PLATFORMS, qi_supported_here
from tests.support.paths import HRI, REPO_ROOT

os.environ.setdefault("QI_LOG_LEVEL", "error")
if not qi_supported_here():
    pytest.skip(
        f"the 'qi' package (LibQi Python bindings) has no wheel for this platform; it exists for "
        f"{QI_PLATFORMS} only",
        allow_module_level=True,
    )
try:
    import qi  # noqa: F401 - the point of this block
except ImportError as exc:
    raise ImportError(
        "the 'qi' package is not installed, but this platform has a wheel: install the test "
        "dependencies with: pip install -e '.[test,pepper]' (the README's test command)"
    ) from exc

from framework.core.bus import EventBus  # noqa: E402
from framework.core.clock import WallClock  # noqa: E402
from framework.core.events import Event, Message  # noqa: E402
from framework.robots.naoqi.config import NaoqiConfig  # noqa: E402
from framework.robots.naoqi.robot import NaoqiRobot  # noqa: E402
from simulator.standin import ScriptedPersonDriver, StandInRobot  # noqa: E402

T = TypeVar("T")
E = TypeVar("E", bound=Event)
#: The clock speed of in-process tests (the stand-in plays reactions at the same speed).
SPEED = 10.0
#: Generous deadline (wall seconds) for one awaited condition on a loaded machine.
DEADLINE_S = 30.0
SECRET = "Zq8-SECRET-pw"


def run(coro: Coroutine[Any, Any, T], timeout_s: float = 90.0) -> T:
    """Run ``coro`` on a fresh loop, bounded by ``timeout_s`` wall seconds."""
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


def robot_url(standin: StandInRobot) -> str:
    """The ``naoqi+tcp://`` URL of an in-process stand-in."""
    return "naoqi+tcp://" + standin.url.split("://", 1)[1]


@contextlib.contextmanager
def running_standin(driver: Any = None, *, speed: float = SPEED, **kwargs: Any) -> Iterator[StandInRobot]:
    """A started in-process stand-in (scripted person: no reactions by default); stopped afterwards."""
    robot = StandInRobot(driver if driver is not None else ScriptedPersonDriver([]), speed=speed, **kwargs)
    robot.start("tcp://127.0.0.1:0")
    try:
        yield robot
    finally:
        robot.stop()


@dataclass
class Env:
    """A connected robot, its bus and everything published on it."""

    robot: NaoqiRobot
    bus: EventBus
    clock: WallClock
    messages: list[Message] = field(default_factory=list)
    _waiters: list[tuple[Callable[[Message], bool], asyncio.Future[Message]]] = field(default_factory=list)

    def _on(self, m: Message) -> None:
        self.messages.append(m)
        for pred, fut in list(self._waiters):
            if not fut.done() and pred(m):
                fut.set_result(m)

    async def wait_for(self, pred: Callable[[Message], bool], timeout_s: float = DEADLINE_S) -> Message:
        """The first message (already seen or future) matching ``pred``."""
        for m in self.messages:
            if pred(m):
                return m
        fut: asyncio.Future[Message] = asyncio.get_running_loop().create_future()
        self._waiters.append((pred, fut))
        return await asyncio.wait_for(fut, timeout_s)

    async def wait_event(self, cls: type[E], timeout_s: float = DEADLINE_S, **fields: Any) -> E:
        """The first event of type ``cls`` whose ``fields`` have the given values."""
        m = await self.wait_for(
            lambda m: isinstance(m.event, cls) and all(getattr(m.event, k) == v for k, v in fields.items()),
            timeout_s,
        )
        assert isinstance(m.event, cls)
        return m.event

    def events(self, cls: type[E]) -> list[E]:
        """Every event of type ``cls`` seen so far."""
        return [m.event for m in self.messages if isinstance(m.event, cls)]


async def connect(standin: StandInRobot, config: NaoqiConfig | None = None) -> Env:
    clock = WallClock(SPEED)
    bus = EventBus(clock)
    await bus.start()
    env = Env(robot=NaoqiRobot(robot_url(standin), config or NaoqiConfig()), bus=bus, clock=clock)
    bus.on("#", env._on, name="test-recorder")
    await env.robot.setup(bus, clock)
    return env


async def close(env: Env) -> None:
    await env.robot.shutdown()
    await env.bus.stop()


def with_robot(
    standin: StandInRobot,
    body: Callable[[Env], Awaitable[None]],
    config: NaoqiConfig | None = None,
    timeout_s: float = 90.0,
) -> None:
    """Connect, run ``body(env)``, always shut down."""

    async def main() -> None:
        env = await connect(standin, config)
        try:
            await body(env)
        finally:
            await close(env)

    run(main(), timeout_s)


async def wait_for_call(
    standin: StandInRobot, service: str, method: str, count: int = 1, timeout_s: float = DEADLINE_S
) -> None:
    """Until the stand-in recorded ``service.method`` ``count`` times (without blocking the loop)."""
    assert await asyncio.to_thread(standin.wait_for_call, service, method, timeout_s, count), (
        f"{service}.{method} was not called {count} time(s) within {timeout_s} s"
    )


# --------------------------------------------------------------------------- processes
def read_line(stream: IO[str], timeout_s: float = DEADLINE_S) -> str:
    """The next line of a subprocess's pipe, waiting at most ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise AssertionError(f"no line within {timeout_s} s")
        ready, _, _ = select.select([stream], [], [], left)
        if ready:
            return stream.readline()


@dataclass
class ServeProcess:
    """``hri robot serve`` in a process of its own (so that it can be killed like a robot)."""

    proc: subprocess.Popen[str]
    url: str  # the naoqi+tcp:// URL to run against
    ready: str  # the ready line

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = DEADLINE_S) -> tuple[int, str, str]:
        """Signal it and collect (exit code, rest of stdout, stderr)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate(timeout=timeout_s)
        return self.proc.returncode, out, err


def spawn_serve(*args: str, env: dict[str, str] | None = None) -> ServeProcess:
    """Start ``hri robot serve --listen tcp://127.0.0.1:0 ARGS`` and wait for its ready line."""
    proc = subprocess.Popen(
        [*HRI, "robot", "serve", "--listen", "tcp://127.0.0.1:0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
        env=env,
    )
    assert proc.stdout is not None
    try:
        line = read_line(proc.stdout, 60.0)
    except AssertionError:
        proc.kill()
        raise
    m = re.search(r"listening on tcp://(\S+) ", line)
    if m is None:
        proc.kill()
        _, err = proc.communicate(timeout=DEADLINE_S)
        raise AssertionError(f"hri robot serve did not start: {line!r} {err!r}")
    return ServeProcess(proc, f"naoqi+tcp://{m.group(1)}", line)

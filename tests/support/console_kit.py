"""Shared helpers of the operator console tests: a scoring decision module, recorded runs, a
WebSocket client standing in for a browser, a session in a background thread, and Debian's
Chromium (the fixtures built on them: tests/framework/runtime/console/conftest.py).

Every wait is for a condition with a generous deadline (:data:`DEADLINE_S`): the tests must pass
on a loaded 2-core machine.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import shutil
import threading
import time
from collections.abc import Callable, Coroutine
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import pytest

from framework.app.session import Session, SessionConfig, SessionResult, run_session
from framework.core.bus import EventBus
from framework.core.events import ModelAdapted
from framework.decision.module import Decision, DecisionContext, DecisionModule, Feedback
from tests.support.paths import INTERVIEW

T = TypeVar("T")

DEADLINE_S = 60.0
#: ``HRI_CONSOLE_SCREENSHOTS=docs/console`` makes the browser tests save the page there.
SCREENSHOTS = os.environ.get("HRI_CONSOLE_SCREENSHOTS", "")
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
]
needs_chromium = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not Path(CHROMIUM).exists(),
        reason="Debian's chromium is not installed (apt-get install chromium); "
        "the console's browser tests drive it",
    ),
]


class ScoringDecision(DecisionModule):
    """A deterministic module that scores every candidate and predicts a reaction, as the MPC
    does, and adapts between talks (its scores shift; it publishes ``ModelAdapted``)."""

    name: ClassVar[str] = "scoring-test"

    def __init__(self, bus: EventBus | None = None) -> None:
        self.bus = bus
        self.talks = 0
        self.samples = 0

    async def decide(self, context: DecisionContext) -> Decision:
        scores: dict[str, float] = {}
        predicted: dict[str, dict[str, float]] = {}
        for i, action in enumerate(context.candidates):
            s = math.sin(1.7 * i + 0.9 * context.round + 0.6 * self.talks)
            scores[action] = round(s, 4)
            good = (s + 1) / 2 * 0.8
            predicted[action] = {"good": round(good, 4), "neutral": 0.2, "bad": round(0.8 - good, 4)}
        best = max(context.candidates, key=lambda a: (scores[a], a))
        return Decision(action=best, scores=scores, predicted=predicted, reason="best expected score")

    async def feedback(self, feedback: Feedback) -> None:
        self.samples += 1

    async def end_talk(self, talk: int) -> None:
        self.talks += 1
        if self.bus is not None:
            await self.bus.publish(
                ModelAdapted(
                    talk=talk,
                    module=self.name,
                    strategy="retrain",
                    samples=self.samples,
                    added=12,
                    compute_s=0.25,
                )
            )


def recorded_run(path: Path, *, talks: int = 1, decision: str = ScoringDecision.name, seed: int = 0) -> Path:
    """A job interview on the virtual clock, logged to ``path`` (run in a thread of its own: the
    calling thread may have a loop running, e.g. playwright's)."""
    cfg = SessionConfig(
        script=INTERVIEW, seed=seed, decision=decision, talks=talks, transcript=False, log=path
    )
    with ThreadPoolExecutor(1) as pool:
        result = pool.submit(run_session, cfg).result(DEADLINE_S)
    assert result.ok, [t.error for t in result.talks]
    return path


def run(coro: Coroutine[Any, Any, T], timeout: float = DEADLINE_S) -> T:
    """Run an async test body on a fresh loop, bounded in time."""

    async def bounded() -> T:
        async with asyncio.timeout(timeout):
            return await coro

    return asyncio.run(bounded())


def wait_until(predicate: Callable[[], bool], what: str, timeout: float = DEADLINE_S) -> None:
    """Poll ``predicate`` from a test thread until it holds."""
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.02)


class WsClient:
    """A browser stand-in: collects messages, sends commands, waits for conditions."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self.messages: list[dict[str, Any]] = []
        self.hello: dict[str, Any] = {}
        self.control: dict[str, Any] = {}
        self.ops: list[tuple[str, Any]] = []
        self._n = 0

    @classmethod
    async def open(cls, url: str, **kwargs: Any) -> WsClient:
        from websockets.asyncio.client import connect

        return cls(await connect(url, proxy=None, open_timeout=DEADLINE_S, **kwargs))

    async def next(self) -> dict[str, Any]:
        msg: dict[str, Any] = json.loads(await self.conn.recv())
        self.messages.append(msg)
        if msg["type"] == "hello":
            self.hello = msg
        elif msg["type"] == "snapshot":
            self.control = msg["control"]
        elif msg["type"] == "frames":
            for f in msg["frames"]:
                for name, payload in f["ops"]:
                    self.ops.append((name, payload))
                    if name == "control":
                        self.control = payload
        return msg

    async def until(
        self, predicate: Callable[[dict[str, Any]], bool], timeout: float = DEADLINE_S
    ) -> dict[str, Any]:
        """Read messages until one satisfies ``predicate``."""
        async with asyncio.timeout(timeout):
            while True:
                msg = await self.next()
                if predicate(msg):
                    return msg

    async def until_control(self, predicate: Callable[[dict[str, Any]], bool]) -> dict[str, Any]:
        if self.control and predicate(self.control):
            return self.control
        await self.until(lambda m: bool(self.control) and predicate(self.control))
        return self.control

    async def command(self, **cmd: Any) -> dict[str, Any]:
        """Send a command; its ack or error."""
        self._n += 1
        n = self._n
        await self.conn.send(json.dumps({"id": n, **cmd}))
        return await self.until(lambda m: m["type"] in ("ack", "error") and m.get("id") == n)

    async def close(self) -> None:
        await self.conn.close()


class SessionThread:
    """``hri run`` (a :class:`Session`) in a background thread, as the browser tests see it."""

    def __init__(self, config: SessionConfig) -> None:
        self.session = Session(config)
        self.session.prepare()
        self.result: Future[SessionResult] = Future()
        self._thread = threading.Thread(target=self._run, name="console-test-session", daemon=True)

    def _run(self) -> None:
        try:
            self.result.set_result(self.session.run())
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            self.result.set_exception(exc)

    def __enter__(self) -> SessionThread:
        self._thread.start()
        wait_until(
            lambda: self.console is not None and self.console.loop is not None or self.result.done(),
            "the console to start",
        )
        return self

    @property
    def console(self) -> Any:
        return self.session.operator_console

    @property
    def url(self) -> str:
        return str(self.console.url)

    def __exit__(self, *exc: object) -> None:
        if not self.result.done() and self.console is not None and self.console.loop is not None:
            self.session.request_stop()  # as Ctrl-C: the run stops cleanly
        self._thread.join(DEADLINE_S)


def open_page(browser: Any, url: str) -> Any:
    """A fresh browser context on ``url``; page errors are collected in ``page.errors``."""
    ctx = browser.new_context(viewport={"width": 1600, "height": 1000})
    ctx.set_default_timeout(DEADLINE_S * 1000)
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.errors = errors
    page.goto(url)
    return page


def wait_js(page: Any, expression: str) -> None:
    """Wait until ``expression`` holds in the page (a function: the page's CSP forbids eval)."""
    page.wait_for_function(f"() => ({expression})", timeout=DEADLINE_S * 1000)


def screenshot(page: Any, name: str, selector: str | None = None) -> None:
    """Save the page (or one element) as ``$HRI_CONSOLE_SCREENSHOTS/name`` when that is set, as a
    small PNG (a 96-colour palette: the page has few colours)."""
    if not SCREENSHOTS:
        return
    from PIL import Image  # matplotlib's dependency; only when screenshots are asked for

    path = Path(SCREENSHOTS) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    (page.locator(selector) if selector else page).screenshot(path=str(path))
    with Image.open(path) as im:
        small = im.convert("RGB").quantize(
            colors=96, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
        )
    small.save(path, optimize=True)

"""The console server end to end with Python WebSocket and HTTP clients (no browser): the
stream to the pages, the autonomy levels, control by one browser at a time, validation before
anything reaches the planner, bounded queues for slow browsers, access control."""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from framework.core.bus import EventBus
from framework.core.clock import WallClock
from framework.core.events import ActivityStarted, LogMessage, Message, OperatorCommand
from framework.runtime.console.auth import TOKEN_ENV, ConsoleToken, TokenError, is_loopback, resolve_token
from framework.runtime.console.commands import ActionSpec
from framework.runtime.console.config import ConsoleConfig, ConsoleError
from framework.runtime.console.replay import ReplayLog
from framework.runtime.console.server import ConsoleServer, console_banner
from framework.runtime.event_log import read_log
from framework.runtime.operator import Proposal
from tests.support.console_kit import DEADLINE_S, WsClient, recorded_run, run
from tests.support.paths import REPO_ROOT
from tests.support.waiting import wait_until

LOOK_AT = ActionSpec(
    "look_at",
    "turn the head",
    {
        "type": "object",
        "properties": {"yaw": {"type": "number", "minimum": -2.1, "maximum": 2.1}},
        "required": ["yaw"],
        "additionalProperties": False,
    },
)
PROPOSAL = Proposal(
    talk=0,
    round=3,
    candidates=("louder", "faster", "nothing"),
    chosen="faster",
    scores={"louder": -0.2, "faster": 0.8, "nothing": 0.0},
    predicted={"faster": {"good": 0.8, "neutral": 0.15, "bad": 0.05}},
    module="mpc",
)
TOKEN = "s3cret-token-0123456789"


@pytest.fixture(scope="module")
def interview(tmp_path_factory: pytest.TempPathFactory, scoring: str) -> list[Message]:
    return read_log(recorded_run(tmp_path_factory.mktemp("server") / "interview.jsonl"))


def ws_url(console: ConsoleServer) -> str:
    return f"ws://127.0.0.1:{console.port}/ws"


def config(**kw: Any) -> ConsoleConfig:
    return ConsoleConfig(port=0, **kw)


async def controller(console: ConsoleServer, name: str = "alice") -> WsClient:
    c = await WsClient.open(ws_url(console))
    await c.until(lambda m: m["type"] == "snapshot")
    ack = await c.command(cmd="take_control", name=name)
    assert ack["type"] == "ack", ack
    return c


async def recording_bus(console: ConsoleServer) -> tuple[EventBus, list[Message]]:
    """A bus the console is attached to, and every message published on it."""
    bus = EventBus(WallClock())
    seen: list[Message] = []
    console.attach(bus)
    bus.on("#", seen.append, maxsize=100_000)
    await bus.start()
    return bus, seen


def commands(seen: list[Message]) -> list[tuple[str, str]]:
    return [(m.event.command, m.event.operator) for m in seen if isinstance(m.event, OperatorCommand)]


def test_a_browser_gets_hello_then_a_snapshot_then_frames(interview: list[Message]) -> None:
    async def body() -> None:
        async with ConsoleServer(config()) as console:
            for m in interview[:200]:
                console.publish(m)
            c = await WsClient.open(ws_url(console))
            hello, snap = await c.next(), await c.next()
            assert hello["type"] == "hello" and hello["mode"] == "live" and hello["client"] == "c1"
            assert snap["type"] == "snapshot" and snap["state"]["events"] == 200
            assert snap["state"]["activity"]["name"] == "job_interview"
            for m in interview[200:]:
                console.publish(m)
            await c.until(lambda m: m["type"] == "frames" and m["frames"][-1]["ev"] == len(interview))
            assert sum(name == "decision" for name, _ in c.ops) >= 12 and any(n == "line" for n, _ in c.ops)
            await c.close()

    run(body())


def test_autonomy_auto_confirm_with_replace_and_deadline_manual_and_cancel() -> None:
    async def body() -> None:
        async with ConsoleServer(config(confirm_deadline_s=30)) as console:
            v = await console.review(PROPOSAL)
            assert (v.action, v.verdict, v.by_operator) == ("faster", "auto", False)
            c = await controller(console)
            assert (await c.command(cmd="autonomy", level="confirm"))["type"] == "ack"
            review = asyncio.ensure_future(console.review(PROPOSAL))
            pending = (await c.until_control(lambda ctl: ctl["pending"] is not None))["pending"]
            assert pending["chosen"] == "faster" and pending["level"] == "confirm"
            assert 0 < pending["deadline_in_s"] <= 30
            bad = await c.command(cmd="decide", proposal=pending["id"], action="gaze_off")
            assert bad["type"] == "error" and "not one of this decision's candidates" in bad["message"]
            assert (await c.command(cmd="decide", proposal=pending["id"], action="louder"))["type"] == "ack"
            v = await review
            assert (v.action, v.proposed, v.verdict) == ("louder", "faster", "replaced")
            assert v.operator == "alice#1"
            late = await c.command(cmd="decide", proposal=pending["id"], action="faster")
            assert late["type"] == "error" and "no longer waiting" in late["message"]
            # no answer before the deadline: the proposal stands
            assert (await c.command(cmd="autonomy", level="confirm", deadline_s=1))["type"] == "ack"
            t0 = time.monotonic()
            v = await console.review(PROPOSAL)
            assert (v.action, v.verdict) == ("faster", "timeout") and time.monotonic() - t0 >= 0.9
            # manual: waits for a choice; switching to auto settles it
            await c.command(cmd="autonomy", level="manual")
            review = asyncio.ensure_future(console.review(PROPOSAL))
            pending = (await c.until_control(lambda ctl: ctl["pending"] is not None))["pending"]
            assert pending["deadline_in_s"] is None
            await c.command(cmd="decide", proposal=pending["id"], action="nothing")
            assert ((await review).action, (await review).verdict) == ("nothing", "chosen")
            review = asyncio.ensure_future(console.review(PROPOSAL))
            await c.until_control(lambda ctl: ctl["pending"] is not None)
            await c.command(cmd="autonomy", level="auto")
            assert (await review).verdict == "auto"
            # a cancelled review (the talk was stopped) is withdrawn from the pages
            await c.command(cmd="autonomy", level="manual")
            review = asyncio.ensure_future(console.review(PROPOSAL))
            await c.until_control(lambda ctl: ctl["pending"] is not None)
            review.cancel()
            await c.until_control(lambda ctl: ctl["pending"] is None)
            await c.close()

    run(body())


def test_a_decision_waiting_for_the_operator_says_so_in_the_transcript() -> None:
    """Manual autonomy with nobody at the page used to wait forever without a word."""

    def waits(seen: list[Message]) -> list[str]:
        return [
            m.event.message for m in seen if isinstance(m.event, LogMessage) and "waiting" in m.event.message
        ]

    async def body() -> None:
        async with ConsoleServer(config(autonomy="manual")) as console:
            bus, seen = await recording_bus(console)
            review = asyncio.ensure_future(console.review(PROPOSAL))
            await wait_until(lambda: waits(seen))
            assert waits(seen) == [
                "round 3: waiting for the operator (manual, no deadline; no browser has control)"
            ]
            review.cancel()
            await bus.stop()
        async with ConsoleServer(config(autonomy="manual", manual_timeout_s=1.0)) as console:
            bus, seen = await recording_bus(console)
            c = await controller(console)
            v = await console.review(PROPOSAL)
            assert (v.action, v.verdict) == ("faster", "timeout")
            await wait_until(lambda: waits(seen))
            assert waits(seen) == ["round 3: waiting for the operator (manual, 1 s deadline)"]
            await c.close()
            await bus.stop()

    run(body())


def test_one_browser_controls_the_others_watch_and_every_command_is_recorded() -> None:
    async def body() -> None:
        async with ConsoleServer(config()) as console:
            bus, seen = await recording_bus(console)
            a = await controller(console, "alice")
            b = await WsClient.open(ws_url(console))
            await b.until(lambda m: m["type"] == "snapshot")
            refused = await b.command(cmd="pause")
            assert refused["type"] == "error" and "alice#1 has it" in refused["message"]
            taken = await b.command(cmd="take_control", name="bob")
            assert taken["type"] == "error" and "take it over" in taken["message"]
            assert (await b.command(cmd="take_control", name="bob", force=True))["type"] == "ack"
            assert "bob#2 took control" in (await a.until(lambda m: m["type"] == "notice"))["message"]
            assert (await b.command(cmd="autonomy", level="confirm", deadline_s=5))["type"] == "ack"
            await b.close()  # the controller leaves: control is released
            await a.until_control(lambda ctl: ctl["controller"] is None and ctl["clients"] == 1)
            await a.close()
            await bus.stop()
        assert commands(seen) == [
            ("take_control", "alice#1"),
            ("take_control", "bob#2"),
            ("autonomy", "bob#2"),
            ("release_control", "bob#2"),
        ]
        autonomy = next(
            m.event for m in seen if isinstance(m.event, OperatorCommand) and m.event.command == "autonomy"
        )
        assert autonomy.params == {"level": "confirm", "deadline_s": 5.0}

    run(body())


def test_invalid_commands_never_reach_the_planner() -> None:
    async def body() -> None:
        async with ConsoleServer(config(), actions=[LOOK_AT]) as console:
            bus, seen = await recording_bus(console)
            c = await controller(console)
            between = await c.command(cmd="say", text="hello")  # no talk yet
            assert between["type"] == "error" and "no talk is running" in between["message"]
            console.publish(Message("planner/activity", ActivityStarted(name="t"), 0.0, 1))
            cases: list[tuple[dict[str, Any], str]] = [
                ({"cmd": "dance"}, "unknown command 'dance'"),
                ({"cmd": "action", "name": "look_att", "params": {"yaw": 0}}, "did you mean 'look_at'?"),
                ({"cmd": "action", "name": "look_at", "params": {"yaw": 5}}, "parameter 'yaw': 5 is greater"),
                ({"cmd": "action", "name": "look_at", "params": {}}, "missing required parameter 'yaw'"),
                ({"cmd": "say", "text": "   "}, "must not be empty"),
                ({"cmd": "stop"}, 'needs "confirm": true'),
                ({"cmd": "say", "text": "x", "volume": 3}, "unknown field(s) volume"),
            ]
            for cmd, expected in cases:
                reply = await c.command(**cmd)
                assert reply["type"] == "error" and expected in reply["message"], (cmd, reply)
            await c.conn.send(b"\x00\x01")
            assert "JSON text" in (await c.until(lambda m: m["type"] == "error"))["message"]
            assert console._interventions.empty()
            assert (await c.command(cmd="action", name="look_at", params={"yaw": 0.5}))["type"] == "ack"
            assert (await c.command(cmd="say", text="Let us take a break."))["type"] == "ack"
            assert (await c.command(cmd="stop", confirm=True))["type"] == "ack"
            got = [await console.intervention() for _ in range(3)]
            assert [(iv.command, iv.action, dict(iv.params), iv.text) for iv in got] == [
                ("action", "look_at", {"yaw": 0.5}, ""),
                ("say", "", {}, "Let us take a break."),
                ("stop", "", {}, ""),
            ]
            assert console.stopped_by == "alice#1"
            await c.close()
            await bus.stop()
        assert [cmd for cmd, _ in commands(seen)] == [
            "take_control",
            "action",
            "say",
            "stop",
            "release_control",
        ]

    run(body())


def test_interventions_the_talk_did_not_take_are_reported_not_carried_out() -> None:
    from framework.core.events import ActivityFinished

    async def body() -> None:
        async with ConsoleServer(config()) as console:
            bus, seen = await recording_bus(console)
            c = await controller(console)
            console.publish(Message("planner/activity", ActivityStarted(name="t"), 0.0, 1))
            assert (await c.command(cmd="say", text="too late"))["type"] == "ack"
            console.publish(Message("planner/activity", ActivityFinished(name="t"), 1.0, 2))
            assert console._interventions.empty()
            await c.until_control(lambda ctl: not ctl["talk_running"])
            await c.close()
            await bus.stop()
        warnings = [m.event.message for m in seen if isinstance(m.event, LogMessage)]
        assert warnings == ["operator say (alice#1) not carried out: the talk ended"]

    run(body())


def test_a_run_can_wait_until_a_page_shows_the_console() -> None:
    async def body() -> None:
        async with ConsoleServer(config()) as console:
            waiting = asyncio.ensure_future(console.wait_for_viewer())
            c = await WsClient.open(ws_url(console))
            await c.until(lambda m: m["type"] == "snapshot")
            await asyncio.sleep(0)
            assert not waiting.done()  # connected, but nothing drawn yet
            assert (await c.command(cmd="ready"))["type"] == "ack"
            assert await waiting >= 0 and console.waited_s >= 0
            await c.close()

    run(body())


def test_pause_holds_the_checkpoint_until_resume() -> None:
    async def body() -> None:
        async with ConsoleServer(config()) as console:
            assert await console.checkpoint() == 0.0
            c = await controller(console)
            assert "next step boundary" in (await c.command(cmd="pause"))["message"]
            waiting = asyncio.ensure_future(console.checkpoint())
            await c.until_control(lambda ctl: ctl["paused"] and ctl["at_boundary"])
            assert not waiting.done()
            await c.command(cmd="resume")
            assert await waiting > 0
            await c.close()

    run(body())


def test_a_browser_that_never_reads_does_not_slow_the_run() -> None:
    """A raw socket completes the handshake and never reads: its queue fills, frames are dropped
    and counted, the browser is resynchronised, and publish() stays cheap."""

    async def body() -> None:
        async with ConsoleServer(config(client_queue=64)) as console:
            sock = socket.create_connection(("127.0.0.1", console.port))
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.sendall(
                b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nUpgrade: websocket\r\n"
                b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                b"Sec-WebSocket-Version: 13\r\n\r\n" % console.port
            )
            head = await asyncio.get_running_loop().run_in_executor(None, sock.recv, 12)
            assert head.startswith(b"HTTP/1.1 101")
            text = "x" * 500
            worst, t0 = 0.0, time.perf_counter()
            for i in range(20_000):
                m = Message("planner/log", LogMessage(message=f"{i} {text}"), float(i), i)
                t = time.perf_counter()
                console.publish(m)
                worst = max(worst, time.perf_counter() - t)
                if i % 200 == 0:
                    await asyncio.sleep(0)  # let the sender run (and block on the full socket)
            stats = console.stats()["clients"]["c1"]
            assert stats["dropped"] > 0 and stats["resyncs"] > 0 and stats["queued"] <= 64
            assert time.perf_counter() - t0 < 60 and worst < 10, worst  # not a hang (the load varies)
            sock.close()

    run(body(), timeout=120)


def test_the_console_leaves_signals_alone_and_a_busy_port_is_a_clean_error() -> None:
    async def body() -> None:
        before = signal.getsignal(signal.SIGINT)
        async with ConsoleServer(config()) as first:
            assert signal.getsignal(signal.SIGINT) is before
            with pytest.raises(ConsoleError, match="cannot listen on 127.0.0.1"):
                await ConsoleServer(ConsoleConfig(port=first.port)).start()
        assert signal.getsignal(signal.SIGINT) is before

    run(body())


def test_the_end_of_the_run_settles_waiting_proposals_and_the_pages_keep_their_state() -> None:
    async def body() -> None:
        console = ConsoleServer(config(autonomy="manual"))
        await console.start()
        c = await controller(console)
        review = asyncio.ensure_future(console.review(PROPOSAL))
        await c.until_control(lambda ctl: ctl["pending"] is not None)
        console.end_of_stream("the run ended")
        assert (await review).verdict == "auto"
        assert (await c.until_control(lambda ctl: ctl["ended"]))["ended_reason"] == "the run ended"
        refused = await c.command(cmd="pause")
        assert refused["type"] == "error" and "ended" in refused["message"]
        await console.stop()
        with pytest.raises(Exception):  # noqa: B017 - the server closed the connection
            async with asyncio.timeout(30):
                while True:
                    await c.next()
        assert c.conn.close_code == 1001

    run(body())


def test_replay_seek_and_the_state_at_a_time(interview: list[Message]) -> None:
    async def body() -> None:
        log = ReplayLog.from_messages(interview)
        middle = (log.start + log.end) / 2
        async with ConsoleServer(config(interactive=False), replay=log) as console:
            c = await WsClient.open(ws_url(console))
            hello = await c.next()
            assert hello["mode"] == "replay" and hello["timeline"]["events"] == len(interview)
            end = await c.until(lambda m: m["type"] == "snapshot")
            assert len(end["state"]["decisions"]) == 12
            await c.command(cmd="seek", t=middle)
            mid = await c.until(lambda m: m["type"] == "snapshot")
            assert mid["replay"]["t"] == middle and 0 < len(mid["state"]["decisions"]) < 12
            refused = await c.command(cmd="take_control")
            assert refused["type"] == "error" and "replay" in refused["message"]
            await c.close()
            async with httpx.AsyncClient(base_url=console.url, trust_env=False) as http:
                at = (await http.get("/api/state", params={"t": str(middle)})).json()
                assert at["replay"]["t"] == middle and at["state"]["t"] <= middle
                assert (await http.get("/api/state", params={"t": "soon"})).status_code == 400

    run(body())


def test_the_page_its_files_and_headers() -> None:
    async def body() -> None:
        async with (
            ConsoleServer(config()) as console,
            httpx.AsyncClient(base_url=console.url, trust_env=False) as http,
        ):
            page = await http.get("/")
            assert page.status_code == 200 and "operator console" in page.text
            assert "default-src 'self'" in page.headers["content-security-policy"]
            assert page.headers["x-frame-options"] == "DENY"
            js = await http.get("/static/app.js")
            assert js.status_code == 200 and js.headers["content-type"].startswith("text/javascript")
            assert (await http.get("/static/../server.py")).status_code == 404
            assert (await http.get("/api/state")).json()["control"]["mode"] == "live"

    run(body())


def test_a_nan_in_the_state_is_sent_as_null_and_counted_and_never_breaks_a_page() -> None:
    """One non-finite number (here in an operator command's parameters) used to make /api/state
    answer 500 and every WebSocket close after hello, for every browser, until the run ended."""

    async def body() -> None:
        async with (
            ConsoleServer(config()) as console,
            httpx.AsyncClient(base_url=console.url, trust_env=False) as http,
        ):
            console.publish(Message("planner/activity", ActivityStarted(name="t"), 0.0, 1))
            params = {"name": "look_at", "params": {"yaw": math.nan, "pitch": 0}}
            console.publish(Message("operator/command", OperatorCommand("action", params, "x#1"), 1.0, 2))
            console.publish(Message("planner/log", LogMessage(message="after"), 2.0, 3))
            state = await http.get("/api/state")
            assert state.status_code == 200, state.text
            assert "NaN" not in state.text and "Infinity" not in state.text
            body = json.loads(state.text)  # strict: Python's json would read NaN too
            assert body["state"]["events"] == 3 and console.stats()["nonfinite"] == 1
            c = await WsClient.open(ws_url(console))
            assert (await c.next())["type"] == "hello"
            snap = await c.until(lambda m: m["type"] == "snapshot")
            assert snap["state"]["events"] == 3
            params = {"name": "look_at", "params": {"yaw": -math.inf}}
            console.publish(Message("operator/command", OperatorCommand("action", params, "x#1"), 3.0, 4))
            console.publish(Message("planner/log", LogMessage(message="still here"), 4.0, 5))
            await c.until(lambda m: m["type"] == "frames" and m["frames"][-1]["ev"] == 5)
            assert (await c.command(cmd="ping"))["type"] == "ack"
            assert console.stats()["nonfinite"] >= 3
            await c.close()

    run(body())


def test_on_the_virtual_clock_the_console_is_watch_only_and_sends_snapshots(interview: list[Message]) -> None:
    async def body() -> None:
        async with ConsoleServer(config(virtual_clock=True, autonomy="confirm")) as console:
            assert (await console.review(PROPOSAL)).verdict == "auto"
            c = await WsClient.open(ws_url(console))
            await c.until(lambda m: m["type"] == "snapshot")
            assert c.control["virtual_clock"] and not c.control["interactive"]
            refused = await c.command(cmd="take_control")
            assert refused["type"] == "error"
            assert "watch-only (the run uses the virtual clock)" in refused["message"]
            for m in interview:
                console.publish(m)  # a burst: folded into (at most a few) snapshots
            console.end_of_stream()
            last = await c.until(lambda m: m["type"] == "snapshot" and m["state"]["events"] == len(interview))
            assert len(last["state"]["decisions"]) == 12 and last["dropped"] == 0
            assert console.stats()["clients"]["c1"]["coalesced"] > 1000
            await c.close()

    run(body())


# ---------------------------------------------------------------------------- access
def test_token_rules_and_sources(tmp_path: Path) -> None:
    assert resolve_token("127.0.0.1", env={}) == ConsoleToken(None)
    new = resolve_token("0.0.0.0", env={})
    assert new.generated and new.value is not None and len(new.value) >= 24 and new.origin == ""
    assert resolve_token("127.0.0.2", env={}).generated
    assert resolve_token("127.0.0.1", require=True, env={}).generated
    f = tmp_path / "token"
    f.write_text(TOKEN + "\n")
    from_file = resolve_token("0.0.0.0", token_file=f, env={TOKEN_ENV: "x" * 20})
    assert from_file == ConsoleToken(TOKEN, origin=f"the file {f}")
    from_env = resolve_token("127.0.0.1", env={TOKEN_ENV: TOKEN})  # given: required on loopback too
    assert from_env == ConsoleToken(TOKEN, origin=f"${TOKEN_ENV}")
    assert resolve_token("0.0.0.0", TOKEN, env={}).origin == "the console's configuration"
    with pytest.raises(TokenError, match=f"the console token in \\${TOKEN_ENV} must be at least 16"):
        resolve_token("0.0.0.0", env={TOKEN_ENV: "short"})
    with pytest.raises(TokenError, match="cannot read the console token"):
        resolve_token("0.0.0.0", token_file=tmp_path / "missing", env={})
    assert is_loopback("127.1.2.3") and is_loopback("[::1]") and not is_loopback("0.0.0.0")


def test_the_banner_prints_only_a_generated_token(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A given token is a secret someone holds already: never printed, not even partially."""
    monkeypatch.setattr(socket, "gethostname", lambda: "vm")
    f = tmp_path / "token"
    f.write_text(TOKEN + "\n")
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    wild = {"host": "0.0.0.0", "port": 18798}
    generated = ConsoleServer(ConsoleConfig(**wild))
    assert generated.token and console_banner(generated) == (
        f"operator console: http://vm:18798/?token={generated.token} "
        "(the token is in the address; it is printed only this once)"
    )
    from_file = console_banner(ConsoleServer(ConsoleConfig(**wild, token_file=f)))
    assert from_file == f"operator console: http://vm:18798/ (the access token is the one in the file {f})"
    given = console_banner(ConsoleServer(ConsoleConfig(**wild, token=TOKEN)))
    assert (
        given
        == "operator console: http://vm:18798/ (the access token is the one in the console's configuration)"
    )
    monkeypatch.setenv(TOKEN_ENV, TOKEN)
    from_env = console_banner(ConsoleServer(ConsoleConfig(**wild)))
    assert from_env == f"operator console: http://vm:18798/ (the access token is the one in ${TOKEN_ENV})"
    for line in (from_file, given, from_env):
        assert TOKEN[:6] not in line
    monkeypatch.delenv(TOKEN_ENV)
    assert console_banner(ConsoleServer(config())) == "operator console: http://127.0.0.1:0/"


def test_off_loopback_every_request_and_websocket_needs_the_token() -> None:
    async def body() -> None:
        # 127.0.0.2 is not the default address: a token is required (and binding works locally)
        async with ConsoleServer(ConsoleConfig(host="127.0.0.2", port=0, token=TOKEN)) as console:
            base = f"http://127.0.0.2:{console.port}"
            async with httpx.AsyncClient(base_url=base, trust_env=False, follow_redirects=False) as http:
                missing = await http.get("/", headers={"accept": "text/html"})
                assert missing.status_code == 401 and "Token required" in missing.text
                assert "<form" in missing.text
                assert TOKEN not in missing.text
                wrong = await http.get("/api/state", headers={"authorization": "Bearer nope-nope-nope-nope"})
                assert wrong.status_code == 403 and wrong.json() == {"error": "Wrong token", "status": 403}
                login = await http.get(f"/?token={TOKEN}")
                assert login.status_code == 303 and login.headers["location"] == "/"
                cookie = login.headers["set-cookie"]
                assert f"hri_console_{console.port}=" in cookie
                assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
                assert (await http.get("/api/state")).status_code == 200  # the cookie
                rebound = await http.get("/", headers={"host": f"evil.example:{console.port}"})
                assert rebound.status_code == 421  # DNS rebinding
            url = f"ws://127.0.0.2:{console.port}/ws"
            with pytest.raises(Exception):  # noqa: B017 - refused at the handshake (HTTP 401)
                await WsClient.open(url)
            with pytest.raises(Exception):  # noqa: B017 - another site's page (cross-site WebSocket)
                await WsClient.open(
                    url, additional_headers={"authorization": f"Bearer {TOKEN}"}, origin="http://evil.example"
                )
            ok = await WsClient.open(
                url,
                additional_headers={"authorization": f"Bearer {TOKEN}"},
                origin=f"http://127.0.0.2:{console.port}",
            )
            assert (await ok.next())["type"] == "hello"
            await ok.close()
        async with ConsoleServer(config()) as local:  # loopback: no token, but still no foreign pages
            with pytest.raises(Exception):  # noqa: B017
                await WsClient.open(ws_url(local), origin="http://evil.example")

    run(body())


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_hri_console_serves_a_log_until_a_stop_signal(two_talks: Path, sig: signal.Signals) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "framework.cli.main", "console", str(two_talks), "--bind", "127.0.0.1:0"],
        cwd=REPO_ROOT,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        banner, serving = proc.stderr.readline(), proc.stderr.readline()
        assert banner.startswith("operator console: http://127.0.0.1:"), banner
        assert serving == "serving until Ctrl-C\n"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=DEADLINE_S)
        assert proc.returncode == 0, err
        assert "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()

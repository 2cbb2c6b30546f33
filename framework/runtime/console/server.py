"""The operator console server: starlette + uvicorn inside the run's event loop.

Live (``hri run SCRIPT --console``, see :mod:`framework.app.session`)::

    console = ConsoleServer(ConsoleConfig(port=8765), actions=registered_actions(), tree=script_tree(s))
    await console.start()                  # binds, serves in a task of the running loop
    console.attach(bus)                    # every bus message goes to the pages; commands to the bus
    print(console_banner(console))         # once (it carries the token, if one was generated)
    Planner(..., operator=console)         # the planner's OperatorHooks: checkpoint, review, intervention
    console.end_of_stream()                # the run is over (the pages keep the final state)
    await console.stop()

Replay (``hri console LOG``): ``ConsoleServer(config, replay=ReplayLog.load(path), tree=...)``;
each browser scrubs through the run with a slider; nothing can be controlled.

uvicorn runs as a task of the host's loop with its signal handling switched off (the run keeps
its own Ctrl-C handling), its logging configuration untouched, lifespan off, and a socket bound
here (a busy port is a clean :class:`ConsoleError`, not ``sys.exit``).

**Never slowing the run.** Everything runs on the run's event loop. :meth:`ConsoleServer.publish`
(the bus handler) is synchronous and bounded: it folds the message into the state model and
offers the resulting frame to each browser's bounded queue (:mod:`.channel`); only the
per-browser sender tasks wait for the network. A slow or closed browser loses frames (counted,
shown on its page, followed by a fresh snapshot), never the run's time.

**Recording.** Every command the console accepts is published on the bus as an
:class:`~framework.core.events.OperatorCommand` when it is accepted; the planner publishes every
verdict as an :class:`~framework.core.events.OperatorDecision`. The JSON Lines log records both.

**Clock.** Every timeout of the console (the ``confirm`` deadline, WebSocket pings, the send
timeout of a stuck browser) runs on the event loop's time. Under the framework's virtual clock
that time is simulated: a deadline would pass at once and a ping would time out before the
browser could answer. A console on a virtual-clock run (``virtual_clock=True``) is therefore
watch-only (``review`` returns the module's choice at once, control commands are refused),
keeps no network timeouts, and sends each browser a snapshot of the state at most every
:data:`VIRTUAL_SEND_INTERVAL_S` wall seconds instead of every change (a virtual interview makes
thousands of events per wall second). ``hri run --console`` uses the wall clock.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING, Any, Literal

import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.types import ASGIApp, Receive, Scope, Send
from starlette.types import Message as AsgiMessage
from starlette.websockets import WebSocket

from framework.core.events import ActivityFinished, ActivityStarted, LogMessage, Message, OperatorCommand
from framework.runtime.console.auth import (
    AccessMiddleware,
    AccessPolicy,
    is_loopback,
    is_wildcard,
    resolve_token,
)
from framework.runtime.console.channel import ClientChannel, Frame, JsonEncoder
from framework.runtime.console.commands import (
    CONTROL_COMMANDS,
    ActionCatalog,
    ActionSpec,
    Command,
    CommandError,
    CommandLimits,
    Decide,
    Pause,
    Ping,
    Ready,
    ReleaseControl,
    Resume,
    RunAction,
    Say,
    Seek,
    SetAutonomy,
    Stop,
    TakeControl,
    parse_command,
    registered_actions,
)
from framework.runtime.console.config import ConsoleConfig, ConsoleError
from framework.runtime.console.replay import ReplayCursor, ReplayLog
from framework.runtime.console.script_tree import script_tree
from framework.runtime.console.state import ConsoleState, finite
from framework.runtime.operator import (
    AutonomyLevel,
    Intervention,
    OperatorVerdict,
    Proposal,
    Verdict,
)

if TYPE_CHECKING:
    from framework.core.bus import EventBus, Subscription
    from framework.dsl.script import ActivityScript

log = logging.getLogger("adaptive_hri.console")

PROTOCOL_VERSION = 1
#: Under a virtual clock, frames go to a browser at most this often (wall seconds).
VIRTUAL_SEND_INTERVAL_S = 1.0
STATIC_FILES: dict[str, str] = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
}
SECURITY_HEADERS: dict[str, str] = {
    "content-security-policy": "default-src 'self'; img-src 'self' data:; style-src 'self'; "
    "script-src 'self'; connect-src 'self'; frame-ancestors 'none'; "
    "base-uri 'none'; form-action 'self'",
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
    "cache-control": "no-store",
    "x-frame-options": "DENY",
}


@dataclass
class _Pending:
    id: str
    proposal: Proposal
    level: AutonomyLevel
    started: float
    deadline: float | None
    future: asyncio.Future[OperatorVerdict]
    poke: asyncio.Future[None] | None = None


class _Bucket:
    """A token bucket: ``rate`` commands per second, bursts up to ``burst``."""

    def __init__(self, rate: float, burst: int) -> None:
        self.rate, self.burst = rate, float(burst)
        self.level = float(burst)
        self.last = time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self.level = min(self.burst, self.level + (now - self.last) * self.rate)
        self.last = now
        if self.level < 1.0:
            return False
        self.level -= 1.0
        return True


class _EmbeddedServer(uvicorn.Server):
    """uvicorn as a task of an existing loop: no signal handlers, a ready event, no polling."""

    def __init__(self, config: uvicorn.Config) -> None:
        super().__init__(config)
        self.ready = asyncio.Event()
        self._exit = asyncio.Event()

    def request_exit(self) -> None:
        """Begin the graceful shutdown."""
        self.should_exit = True
        self._exit.set()

    async def main_loop(self) -> None:
        """Wait for :meth:`request_exit` instead of waking every 0.1 s: under the framework's
        virtual clock those ticks would be thousands of extra loop iterations per run."""
        await self.on_tick(0)  # sets the default response headers once
        await self._exit.wait()

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        """The host keeps its own SIGINT/SIGTERM handling."""
        yield

    def install_signal_handlers(self) -> None:  # uvicorn < 0.29 calls this instead
        """The host keeps its own SIGINT/SIGTERM handling."""

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        await super().startup(sockets=sockets)
        self.ready.set()


class _Headers:
    """ASGI middleware adding :data:`SECURITY_HEADERS` to every HTTP response."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        self._extra = [(k.encode(), v.encode()) for k, v in SECURITY_HEADERS.items()]

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: AsgiMessage) -> None:
            if message["type"] == "http.response.start":
                present = {k.lower() for k, _ in message.get("headers", [])}
                message["headers"] = [
                    *message.get("headers", []),
                    *((k, v) for k, v in self._extra if k not in present),
                ]
            await send(message)

        await self.app(scope, receive, send_with_headers)


def _proposal_dict(p: Proposal) -> dict[str, Any]:
    return {
        "talk": p.talk,
        "round": p.round,
        "candidates": list(p.candidates),
        "chosen": p.chosen,
        "scores": {k: finite(v) for k, v in p.scores.items()},
        "predicted": {k: {lk: finite(lv) for lk, lv in v.items()} for k, v in p.predicted.items()},
        "module": p.module,
        "reason": p.reason,
    }


def _static(name: str) -> bytes:
    return resources.files(__name__.rpartition(".")[0]).joinpath("static", name).read_bytes()


#: The console's bus subscription must see every decision (it drops nothing itself; the
#: per-browser queues are where a slow browser loses frames).
CONSOLE_QUEUE = 100_000


class ConsoleServer:
    """The operator console; see the module docs. It is the planner's
    :class:`~framework.runtime.operator.OperatorHooks`."""

    def __init__(
        self,
        config: ConsoleConfig | None = None,
        *,
        actions: Sequence[ActionSpec] = (),
        tree: Mapping[str, Any] | None = None,
        replay: ReplayLog | None = None,
    ) -> None:
        self.config = cfg = config or ConsoleConfig()
        self.mode: Literal["live", "replay"] = "replay" if replay is not None else "live"
        self.catalog = ActionCatalog(actions)
        self.tree = dict(tree) if tree is not None else (replay.flat_tree() if replay is not None else None)
        self.replay = replay
        self.interactive = cfg.interactive and replay is None and not cfg.virtual_clock
        self.state = ConsoleState(self.tree, cfg.state_limits)
        self.command_limits = CommandLimits(max_message_bytes=cfg.max_message_bytes)
        found = resolve_token(cfg.host, cfg.token, cfg.token_file, cfg.require_token)
        self.token, self.token_generated = found.value, found.generated
        #: Where a given token comes from ("" for a generated one or none): see :func:`console_banner`.
        self.token_origin = found.origin
        self._clients: dict[str, ClientChannel] = {}
        self._cursors: dict[str, ReplayCursor] = {}
        self._n_clients = 0
        self._frame_k = 0
        self._controller: ClientChannel | None = None
        self._autonomy: AutonomyLevel = cfg.autonomy
        self._deadline_s = cfg.confirm_deadline_s
        self._paused = False
        self._at_boundary = False
        self._running = asyncio.Event()
        self._running.set()
        self._pending: _Pending | None = None
        self._n_proposals = 0
        self._interventions: asyncio.Queue[Intervention] = asyncio.Queue(cfg.intervention_queue)
        #: The bus the console shows and records commands on (set by :meth:`attach`).
        self.bus: EventBus | None = None
        self._viewer = asyncio.Event()
        #: Wall seconds :meth:`wait_for_viewer` waited.
        self.waited_s = 0.0
        #: Who asked to stop the talk ('' if nobody did).
        self.stopped_by = ""
        self._ended = False
        self._ended_reason = ""
        self._closed = False
        self._connections = 0
        self._server: _EmbeddedServer | None = None
        self._task: asyncio.Task[None] | None = None
        self._socket: socket.socket | None = None
        self.port = cfg.port
        #: The event loop the console serves in (set by :meth:`start`).
        self.loop: asyncio.AbstractEventLoop | None = None
        self.published = 0
        self.publish_errors = 0
        #: Encodes everything sent to browsers; counts non-finite numbers sent as null.
        self.encoder = JsonEncoder()

    # ================================================================== lifecycle
    @property
    def url(self) -> str:
        """The console's address (without the token)."""
        host = self.config.host
        if is_wildcard(host):
            host = "127.0.0.1" if ":" not in host else "[::1]"
        elif ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}/"

    @property
    def login_url(self) -> str:
        """The address to open: with ``?token=`` when a token is needed (print it once)."""
        return self.url + (f"?token={self.token}" if self.token else "")

    async def start(self) -> None:
        """Bind and start serving in a task of the running loop; returns once it accepts."""
        if self._task is not None:
            raise ConsoleError("the console is already started")
        cfg = self.config
        family = socket.AF_INET6 if ":" in cfg.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((cfg.host.strip("[]"), cfg.port))
            sock.listen(64)
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            raise ConsoleError(
                f"the console cannot listen on {cfg.host}:{cfg.port}: {exc.strerror or exc}"
            ) from None
        self._socket = sock
        self.port = int(sock.getsockname()[1])
        self.loop = asyncio.get_running_loop()
        policy = AccessPolicy.for_bind(cfg.host, self.port, self.token, cfg.extra_hosts)
        app = _Headers(AccessMiddleware(self._app(), policy))
        ucfg = uvicorn.Config(
            app,
            log_config=None,
            log_level="warning",
            access_log=False,
            lifespan="off",
            ws="websockets-sansio",
            ws_max_size=4 * cfg.max_message_bytes,
            ws_per_message_deflate=cfg.compress if cfg.compress is not None else not is_loopback(cfg.host),
            ws_ping_interval=None if cfg.virtual_clock else 20.0,
            ws_ping_timeout=None if cfg.virtual_clock else 20.0,
            timeout_graceful_shutdown=2,
            server_header=False,
            proxy_headers=False,
        )
        self._server = server = _EmbeddedServer(ucfg)
        self._task = asyncio.get_running_loop().create_task(server.serve(sockets=[sock]), name="hri-console")
        ready = asyncio.ensure_future(server.ready.wait())
        await asyncio.wait({ready, self._task}, return_when=asyncio.FIRST_COMPLETED)
        if not ready.done():
            ready.cancel()
            failure = self._task.exception() if not self._task.cancelled() else None
            raise ConsoleError(f"the console did not start: {failure!r}")
        log.info("console serving at %s (%s)", self.url, self.mode)

    def end_of_stream(self, reason: str = "the run ended") -> None:
        """The run is over: the pages say so and keep showing the final state."""
        if self._ended:
            return
        self._ended, self._ended_reason = True, reason
        if self._pending is not None:
            self._settle(self._pending, self._pending.proposal.chosen, "auto", "")
        self._set_paused(False)
        self._broadcast_control()
        for client in self._clients.values():
            client.flush()

    async def stop(self, drain_s: float = 2.0) -> None:
        """Send each browser what it still has queued (the final state; at most ``drain_s``
        wall seconds), close the browsers (they show "run ended"), stop serving; idempotent."""
        if self._closed:
            return
        self.end_of_stream()
        end = time.monotonic() + drain_s
        while any(c.busy for c in self._clients.values()) and time.monotonic() < end:
            await asyncio.sleep(0.005)  # wall time: also under the virtual clock
        self._closed = True
        for client in list(self._clients.values()):
            client.close()
        end = time.monotonic() + drain_s
        while self._connections and time.monotonic() < end:  # each page is told "run ended" (1001)
            await asyncio.sleep(0.005)
        if self._server is not None:
            self._server.request_exit()
        if self._task is not None:
            try:
                async with asyncio.timeout(5.0):
                    await asyncio.shield(self._task)
            except TimeoutError:
                self._task.cancel()
                with contextlib.suppress(BaseException):
                    await self._task
            except Exception as exc:  # noqa: BLE001 - stopping must not fail the host
                log.warning("console server ended with %s", exc)

    async def __aenter__(self) -> ConsoleServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def wait_for_viewer(self) -> float:
        """Return once a browser shows the console (it has drawn its first snapshot; at once if
        one has); the wall seconds waited (also in :attr:`waited_s`)."""
        t0 = time.perf_counter()
        await self._viewer.wait()
        self.waited_s = time.perf_counter() - t0
        return self.waited_s

    # ================================================================== producer API
    def attach(self, bus: EventBus) -> Subscription:
        """Show every message of ``bus`` (one ordered subscription to ``#``) and record the
        operator's commands on it as ``OperatorCommand`` events."""
        self.bus = bus
        return bus.on("#", self.publish, name="console", maxsize=CONSOLE_QUEUE)

    def publish(self, message: Message) -> None:
        """Show one bus message; never waits and never raises."""
        if self.mode != "live":
            raise RuntimeError("publish() is for live consoles; a replay console serves its log")
        self.published += 1
        try:
            ops = self.state.apply(message)
            if ops:
                self._offer_ops(ops, "perceived" if len(ops) == 1 and ops[0][0] == "perceived" else "")
            if isinstance(message.event, ActivityStarted | ActivityFinished):
                if isinstance(message.event, ActivityFinished):
                    self._drop_interventions("the talk ended")
                self._broadcast_control()  # say / action / stop are possible during a talk only
        except Exception:  # noqa: BLE001 - the run must never see a console failure
            self.publish_errors += 1
            if self.publish_errors in (1, 10, 100) or self.publish_errors % 1000 == 0:
                log.exception("console: publish failed (%d times)", self.publish_errors)

    def _offer_ops(self, ops: list[tuple[str, Any]], coalesce: str = "") -> None:
        """One frame of ``ops`` to every browser (never waits)."""
        if not ops or not self._clients:
            return
        self._frame_k += 1
        frame = Frame(self._frame_k, self.state.t, self.state.events, ops, coalesce)
        for client in self._clients.values():
            client.offer(frame)

    # ================================================================== planner API
    @property
    def autonomy(self) -> AutonomyLevel:
        return self._autonomy

    @property
    def paused(self) -> bool:
        return self._paused

    async def checkpoint(self) -> float:
        """Call at every step boundary: returns at once unless paused, else when resumed (or
        the console ends). Returns the seconds spent paused."""
        if not self._paused or self._closed:
            return 0.0
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        self._at_boundary = True
        self._broadcast_control()
        try:
            while self._paused and not self._closed and not self._ended:
                await self._running.wait()
        finally:
            self._at_boundary = False
            self._broadcast_control()
        return loop.time() - t0

    async def review(self, proposal: Proposal) -> OperatorVerdict:
        """Let the operator settle a decision proposal according to the autonomy level.

        ``auto`` (or a watch-only / ended console): returns the proposal at once. ``confirm``:
        waits up to the deadline for the operator to approve or replace it; then the proposal
        stands (verdict ``timeout``). ``manual``: waits for the operator's choice (up to
        ``manual_timeout_s`` if set). Switching to ``auto`` while it waits settles it at once.
        Cancelling the caller (the talk is stopped) withdraws the proposal from the pages.
        """
        if self.mode != "live":
            raise RuntimeError("review() is for live consoles")
        level = self._autonomy
        if not self.interactive:  # watch-only: nobody can be asked
            return OperatorVerdict.auto(proposal)
        if level == "auto" or self._ended or self._closed:
            return OperatorVerdict.auto(proposal, level)
        if self._pending is not None:
            raise RuntimeError("review() is already waiting for another proposal")
        loop = asyncio.get_running_loop()
        self._n_proposals += 1
        now = loop.time()
        p = _Pending(
            id=f"p{self._n_proposals}",
            proposal=proposal,
            level=level,
            started=now,
            deadline=self._deadline_for(level, now),
            future=loop.create_future(),
        )
        self._pending = p
        self._broadcast_control()
        limit = "no deadline" if p.deadline is None else f"{p.deadline - now:g} s deadline"
        nobody = "" if self._controller is not None else "; no browser has control"
        self._log("info", f"round {proposal.round}: waiting for the operator ({level}, {limit}{nobody})")
        try:
            while not p.future.done():
                timeout = None if p.deadline is None else p.deadline - loop.time()
                if timeout is not None and timeout <= 0:
                    self._settle(p, proposal.chosen, "timeout", "")
                    break
                p.poke = loop.create_future()
                waiting: set[asyncio.Future[Any]] = {p.future, p.poke}
                await asyncio.wait(waiting, timeout=timeout)
            return p.future.result()
        finally:
            if p.poke is not None and not p.poke.done():
                p.poke.cancel()
            if self._pending is p:
                self._pending = None
                self._broadcast_control()

    async def intervention(self) -> Intervention:
        """The next say / action / stop the operator asked for (validated), in order."""
        return await self._interventions.get()

    def _drop_interventions(self, why: str) -> None:
        """Interventions the planner did not take before the talk ended are not carried out."""
        while not self._interventions.empty():
            iv = self._interventions.get_nowait()
            what = f"{iv.command} '{iv.action}'" if iv.command == "action" else iv.command
            self._log("warning", f"operator {what} ({iv.operator}) not carried out: {why}")

    def _log(self, level: str, message: str) -> None:
        if self.bus is not None:
            self.bus.publish_nowait(LogMessage(level=level, message=message))

    def stats(self) -> dict[str, Any]:
        """Counters for the host and the benchmark."""
        return {
            "published": self.published,
            "events": self.state.events,
            "frames": self._frame_k,
            "publish_errors": self.publish_errors,
            "nonfinite": self.encoder.nonfinite,
            "clients": {
                c.id: {
                    "dropped": c.dropped,
                    "resyncs": c.resyncs,
                    "coalesced": c.coalesced,
                    "sent_frames": c.sent_frames,
                    "sent_messages": c.sent_messages,
                    "queued": c.queued,
                }
                for c in self._clients.values()
            },
        }

    # ================================================================== control state
    def _deadline_for(self, level: AutonomyLevel, now: float) -> float | None:
        if level == "confirm":
            return now + self._deadline_s
        if level == "manual" and self.config.manual_timeout_s is not None:
            return now + self.config.manual_timeout_s
        return None

    def _settle(self, p: _Pending, action: str, verdict: Verdict, operator: str) -> None:
        if p.future.done():
            return
        loop = asyncio.get_running_loop()
        p.future.set_result(
            OperatorVerdict(
                action=action,
                proposed=p.proposal.chosen,
                verdict=verdict,
                autonomy=p.level,
                talk=p.proposal.talk,
                round=p.proposal.round,
                operator=operator,
                waited_s=loop.time() - p.started,
            )
        )
        if p.poke is not None and not p.poke.done():
            p.poke.set_result(None)

    def _apply_autonomy(self, level: AutonomyLevel, deadline_s: float | None) -> None:
        self._autonomy = level
        if deadline_s is not None:
            self._deadline_s = float(deadline_s)
        p = self._pending
        if p is not None and not p.future.done():
            if level == "auto":
                p.level = "auto"
                self._settle(p, p.proposal.chosen, "auto", "")
            else:
                p.level = level
                p.deadline = self._deadline_for(level, asyncio.get_running_loop().time())
                if p.poke is not None and not p.poke.done():
                    p.poke.set_result(None)
        self._broadcast_control()

    def _set_paused(self, paused: bool) -> None:
        self._paused = paused
        if paused:
            self._running.clear()
        else:
            self._running.set()

    def _control(self) -> dict[str, Any]:
        p = self._pending
        pending = None
        if p is not None and not p.future.done():
            now = asyncio.get_running_loop().time()
            pending = {
                **_proposal_dict(p.proposal),
                "id": p.id,
                "level": p.level,
                "waited_s": now - p.started,
                "deadline_in_s": None if p.deadline is None else max(0.0, p.deadline - now),
            }
        c = self._controller
        return {
            "mode": self.mode,
            "interactive": self.interactive,
            "virtual_clock": self.config.virtual_clock,
            "controller": c.id if c else None,
            "controller_label": c.label if c else "",
            "autonomy": self._autonomy,
            "deadline_s": self._deadline_s,
            "manual_timeout_s": self.config.manual_timeout_s,
            "paused": self._paused,
            "at_boundary": self._at_boundary,
            "pending": pending,
            "talk_running": self._talk_running(),
            "ended": self._ended,
            "ended_reason": self._ended_reason,
            "clients": len(self._clients),
        }

    def _broadcast_control(self) -> None:
        if self._clients:
            self._offer_ops([("control", self._control())], "control")

    def _snapshot(self, client: ClientChannel) -> dict[str, Any]:
        cursor = self._cursors.get(client.id)
        if cursor is not None:
            return {"state": cursor.state.snapshot(), "control": self._control(), "replay": cursor.position()}
        return {"state": self.state.snapshot(), "control": self._control()}

    def _record(self, command: str, params: dict[str, Any], operator: str) -> None:
        """Record an accepted command on the bus (the log keeps it)."""
        if self.bus is not None:
            self.bus.publish_nowait(OperatorCommand(command=command, params=params, operator=operator))

    def _talk_running(self) -> bool:
        a = self.state.activity
        return a is not None and a.get("status") == "running"

    # ================================================================== web app
    def _app(self) -> Starlette:
        return Starlette(
            routes=[
                Route("/", self._index),
                Route("/static/{name}", self._static_file),
                Route("/api/auth", self._api_auth),
                Route("/api/state", self._api_state),
                WebSocketRoute("/ws", self._ws),
            ]
        )

    async def _index(self, request: Request) -> Response:
        return Response(_static("index.html"), media_type=STATIC_FILES["index.html"])

    async def _static_file(self, request: Request) -> Response:
        name = request.path_params["name"]
        if name not in STATIC_FILES:
            return JSONResponse({"error": "not found"}, status_code=404)
        return Response(_static(name), media_type=STATIC_FILES[name])

    async def _api_auth(self, request: Request) -> Response:
        return JSONResponse({"ok": True, "mode": self.mode})

    async def _api_state(self, request: Request) -> Response:
        """The state as JSON (live: now; replay: at ``?t=SECONDS``, default the end)."""
        if self.replay is not None:
            try:
                t = float(request.query_params.get("t", self.replay.end))
            except ValueError:
                return JSONResponse({"error": "t must be a number of seconds"}, status_code=400)
            cursor = ReplayCursor(self.replay, self.tree, self.config.state_limits)
            cursor.seek(t)
            body: dict[str, Any] = {"state": cursor.state.snapshot(), "replay": cursor.position()}
        else:
            body = {"state": self.state.snapshot(), "control": self._control(), "stats": self.stats()}
        return Response(self.encoder.dumps(body), media_type="application/json")

    def _hello(self, client: ClientChannel) -> dict[str, Any]:
        return {
            "type": "hello",
            "protocol": PROTOCOL_VERSION,
            "client": client.id,
            "label": client.label,
            "mode": self.mode,
            "title": self.config.title,
            "actions": self.catalog.to_list(),
            "tree": self.tree,
            "limits": {
                "max_message_bytes": self.config.max_message_bytes,
                "max_say_chars": self.command_limits.max_say_chars,
            },
            "timeline": self.replay.timeline() if self.replay is not None else None,
        }

    async def _ws(self, websocket: WebSocket) -> None:
        if self._closed or len(self._clients) >= self.config.max_clients:
            reason = "the console is closed" if self._closed else "too many browsers"
            await websocket.close(code=1013, reason=reason)
            return
        await websocket.accept()
        self._connections += 1
        try:
            await self._serve_browser(websocket)
        finally:
            self._connections -= 1

    async def _serve_browser(self, websocket: WebSocket) -> None:
        self._n_clients += 1
        virtual = self.config.virtual_clock
        client = ClientChannel(
            self._n_clients,
            self.config.client_queue,
            None if virtual else self.config.send_timeout_s,
            min_interval_s=VIRTUAL_SEND_INTERVAL_S if virtual else 0.0,
            encoder=self.encoder,
        )
        if self.replay is not None:
            cursor = ReplayCursor(self.replay, self.tree, self.config.state_limits)
            cursor.seek(self.replay.end)
            self._cursors[client.id] = cursor
        self._clients[client.id] = client
        client.send_direct(self._hello(client))
        sender = asyncio.get_running_loop().create_task(
            client.run(websocket, self._snapshot), name=f"hri-console-send:{client.id}"
        )
        self._broadcast_control()
        bucket = _Bucket(self.config.commands_per_s, self.config.command_burst)
        try:
            while not client.closed:
                receive = asyncio.ensure_future(websocket.receive())
                await asyncio.wait({receive, sender}, return_when=asyncio.FIRST_COMPLETED)
                if not receive.done():
                    receive.cancel()
                    break  # the sender ended: the connection is gone or too slow
                message = receive.result()
                if message["type"] == "websocket.disconnect":
                    break
                text = message.get("text")
                if text is None:
                    client.send_direct({"type": "error", "id": None, "message": "send commands as JSON text"})
                elif not bucket.take():
                    client.send_direct(
                        {"type": "error", "id": None, "message": "too many commands; slow down"}
                    )
                else:
                    self._handle(client, text)
        except Exception as exc:  # noqa: BLE001 - one browser's failure ends that browser only
            log.debug("console: browser %s: %s", client.label, exc)
        finally:
            client.close()
            self._clients.pop(client.id, None)
            self._cursors.pop(client.id, None)
            if self._controller is client:
                self._controller = None
                if not self._closed:
                    self._record("release_control", {"reason": "the browser went away"}, client.label)
            sender.cancel()
            with contextlib.suppress(BaseException):
                await sender
            if not self._closed:
                self._broadcast_control()
            elif websocket.client_state.name == "CONNECTED":
                with contextlib.suppress(Exception):
                    await websocket.close(code=1001, reason=self._ended_reason or "the console stopped")

    # ================================================================== commands
    def _handle(self, client: ClientChannel, text: str) -> None:
        try:
            msg_id, command = parse_command(text, self.catalog, self.command_limits)
        except CommandError as exc:
            client.send_direct({"type": "error", "id": exc.msg_id, "message": str(exc)})
            return
        try:
            message = self._execute(client, command)
        except CommandError as exc:
            client.send_direct({"type": "error", "id": msg_id, "message": str(exc)})
            return
        client.send_direct({"type": "ack", "id": msg_id, "message": message})

    def _execute(self, client: ClientChannel, command: Command) -> str:
        if isinstance(command, Ping):
            return "pong"
        if isinstance(command, Ready):
            self._viewer.set()  # a page shows the run (wait_for_viewer)
            return "ready"
        if isinstance(command, Seek):
            cursor = self._cursors.get(client.id)
            if cursor is None:
                raise CommandError("seek is only for replayed runs")
            cursor.seek(command.t)
            client.resync = True  # the snapshot at the new position
            return f"at {cursor.t:.2f} s"
        if self.mode == "replay":
            raise CommandError("this is a replay: nothing can be controlled")
        if not self.interactive:
            why = " (the run uses the virtual clock)" if self.config.virtual_clock else ""
            raise CommandError(f"this console is watch-only{why}")
        if isinstance(command, TakeControl):
            return self._take_control(client, command)
        if isinstance(command, ReleaseControl):
            if self._controller is not client:
                raise CommandError("you do not have control")
            self._controller = None
            self._record("release_control", {}, client.label)
            self._broadcast_control()
            return "control released"
        assert isinstance(command, CONTROL_COMMANDS)
        if self._ended:
            raise CommandError("the run has ended")
        if self._controller is not client:
            who = self._controller.label if self._controller else "nobody"
            raise CommandError(f"you do not have control ({who} has it): take control first")
        return self._operate(client, command)

    def _take_control(self, client: ClientChannel, command: TakeControl) -> str:
        current = self._controller
        if current is client:
            if command.name:
                client.name = command.name
                self._broadcast_control()
            return "you have control"
        if current is not None and not command.force:
            raise CommandError(f"{current.label} has control; take it over to control from here")
        if command.name:
            client.name = command.name
        self._controller = client
        if current is not None:
            current.send_direct({"type": "notice", "message": f"{client.label} took control"})
        self._record("take_control", {"force": current is not None}, client.label)
        self._broadcast_control()
        return "you have control"

    def _operate(self, client: ClientChannel, command: Command) -> str:
        who = client.label
        if isinstance(command, Pause):
            if self._paused:
                return "already paused"
            self._set_paused(True)
            self._record("pause", {}, who)
            self._broadcast_control()
            return "pausing at the next step boundary"
        if isinstance(command, Resume):
            if not self._paused:
                return "not paused"
            self._set_paused(False)
            self._record("resume", {}, who)
            self._broadcast_control()
            return "resumed"
        if isinstance(command, SetAutonomy):
            params: dict[str, Any] = {"level": command.level}
            if command.deadline_s is not None:
                params["deadline_s"] = command.deadline_s
            self._apply_autonomy(command.level, command.deadline_s)
            self._record("autonomy", params, who)
            return f"autonomy {command.level}"
        if isinstance(command, Decide):
            return self._decide(client, command)
        if not self._talk_running():
            raise CommandError("no talk is running: say, actions and stop are carried out during a talk")
        iv: Intervention
        params = {}
        if isinstance(command, Say):
            iv, params = Intervention("say", who, text=command.text), {"text": command.text}
        elif isinstance(command, RunAction):
            iv = Intervention("action", who, action=command.name, params=command.params)
            params = {"name": command.name, "params": command.params}
        else:
            assert isinstance(command, Stop)
            iv = Intervention("stop", who)
        try:
            self._interventions.put_nowait(iv)
        except asyncio.QueueFull:
            raise CommandError("the run is not taking commands right now; try again") from None
        if iv.command == "stop":
            self.stopped_by = who
        self._record(iv.command, params, who)
        done = {"say": "saying it now", "action": f"running {iv.action}", "stop": "stopping the talk"}
        return done[iv.command]

    def _decide(self, client: ClientChannel, command: Decide) -> str:
        p = self._pending
        if p is None or p.id != command.proposal or p.future.done():
            raise CommandError("that proposal is no longer waiting (it was settled or withdrawn)")
        if command.action not in p.proposal.candidates:
            raise CommandError(f"{command.action!r} is not one of this decision's candidates")
        verdict: Verdict = "chosen"
        if p.level == "confirm":
            verdict = "approved" if command.action == p.proposal.chosen else "replaced"
        self._settle(p, command.action, verdict, client.label)
        return f"{verdict}: {command.action}"


def console_banner(console: ConsoleServer) -> str:
    """The line a CLI prints once when the console is up (bound to every address: with this
    machine's name, for the other machines of the lab).

    Only a token the console generated itself is printed (in the address: the operator has no
    other way to learn it); a given token is a secret someone already holds and is never
    printed: the line says where it comes from instead."""
    url = console.url
    if is_wildcard(console.config.host):
        url = f"http://{socket.gethostname()}:{console.port}/"
    if console.token_generated:
        note = " (the token is in the address; it is printed only this once)"
        return f"operator console: {url}?token={console.token}{note}"
    if console.token:
        return f"operator console: {url} (the access token is the one in {console.token_origin})"
    return f"operator console: {url}"


async def open_live_console(config: ConsoleConfig, bus: EventBus, script: ActivityScript) -> ConsoleServer:
    """A started console showing ``bus``, offering every registered action, with the tree of
    ``script`` (what ``hri run --console`` opens)."""
    console = ConsoleServer(config, actions=registered_actions(), tree=script_tree(script))
    await console.start()
    console.attach(bus)
    return console

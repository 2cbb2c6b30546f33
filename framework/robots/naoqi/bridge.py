"""An asyncio bridge over libqi (the ``qi`` Python bindings).

Everything the backend sends to the robot goes through :meth:`QiBridge.call`: the call is made
with ``_async=True`` (libqi returns a ``qi.Future`` at once), the future's completion callback -
which libqi runs on one of its own threads, or inline when the future is already finished - hands
the result to the event loop with ``loop.call_soon_threadsafe``, and the await is bounded by a
timeout in wall seconds. A call that hangs on the robot therefore raises :class:`CallTimeout`
instead of freezing the run (the remote call itself cannot be aborted: libqi's ``cancel`` only
affects cancelable futures; the late answer is discarded).

ALMemory events are bridged the same way: ``ALMemory.subscriber(key)`` returns a remote object
whose ``signal`` the bridge connects to; the callback runs on a qi thread and schedules the
handler on the loop. The bridge keeps every subscriber object referenced (a dropped subscriber
stops the events) and disconnects the signal links on :meth:`close`.

A dropped connection fires ``session.disconnected`` (on a qi thread); the bridge then sets
:attr:`QiBridge.disconnected`, fails every pending call with :class:`RobotDisconnected` and calls
the registered listeners on the loop.

``qi`` is imported lazily so that the rest of the package works where no ``qi`` wheel exists
(macOS, Windows, aarch64: only manylinux x86_64 wheels are published).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from framework.robots.naoqi.errors import (
    CallTimeout,
    LoginRefused,
    QiUnavailable,
    RobotCallError,
    RobotDisconnected,
    RobotUnreachable,
    one_line,
    scrub,
)
from framework.robots.naoqi.url import RobotUrl

log = logging.getLogger("adaptive_hri.naoqi")

EventHandler = Callable[[Any], None]

#: libqi errors of a call whose connection (or service) went away (measured: a killed peer gives
#: "Session closed", a closed server "Service removed", later calls "Socket is not connected").
CONNECTION_LOST: tuple[str, ...] = (
    "session closed",
    "service removed",
    "socket is not connected",
    "not connected",
    "connection closed",
)


#: Where ``qi`` 3.1.5 has wheels (``cp38``-``cp312``, ``manylinux_2_17_x86_64``; no sdist).
QI_PLATFORMS = "Linux x86_64 (glibc 2.17 or later) with CPython 3.8-3.12"


def qi_supported_here() -> bool:
    """Whether this interpreter and platform match a published ``qi`` wheel."""
    return (
        sys.platform.startswith("linux")
        and platform.machine() in ("x86_64", "AMD64")
        and platform.python_implementation() == "CPython"
        and (3, 8) <= sys.version_info[:2] <= (3, 12)
    )


def import_qi() -> Any:
    """The ``qi`` module, or one :class:`QiUnavailable` line saying what is missing and why.

    Sets ``QI_LOG_LEVEL=error`` unless the user chose a level (libqi prints a harmless
    ``qi.path.sdklayout`` warning and connection chatter at the default level).
    """
    os.environ.setdefault("QI_LOG_LEVEL", "error")
    try:
        import qi  # optional: the pepper extra (qi wheels exist for Linux x86_64 only)
    except ImportError as exc:
        here = (
            f"{platform.system()} {platform.machine()}, {platform.python_implementation()} "
            f"{sys.version_info.major}.{sys.version_info.minor}"
        )
        if not qi_supported_here():
            raise QiUnavailable(
                f"the NAOqi backend needs the 'qi' package (LibQi Python bindings), which is "
                f"not available for this platform ({here}); qi exists for {QI_PLATFORMS} "
                f"only"
            ) from None
        raise QiUnavailable(
            f"the NAOqi backend needs the 'qi' package (LibQi Python bindings), which is not "
            f"installed ({exc}); install it with: pip install 'adaptive-hri[pepper]'"
        ) from None
    return qi


class _Authenticator:
    """libqi client authenticator (``initialAuthData`` -> ``{'user', 'token'}``)."""

    def __init__(self, user: str, token: str) -> None:
        self._user = user
        self._token = token

    def initialAuthData(self) -> dict[str, str]:  # noqa: N802 - name required by libqi
        return {"user": self._user, "token": self._token}

    def __repr__(self) -> str:
        return f"_Authenticator(user={self._user!r}, token='***')"


class _AuthenticatorFactory:
    """libqi client authenticator factory (``newAuthenticator``)."""

    def __init__(self, user: str, token: str) -> None:
        self._user = user
        self._token = token

    def newAuthenticator(self) -> _Authenticator:  # noqa: N802 - name required by libqi
        return _Authenticator(self._user, self._token)

    def __repr__(self) -> str:
        return f"_AuthenticatorFactory(user={self._user!r}, token='***')"


def classify_connect_error(message: str, url: RobotUrl) -> Exception:
    """The backend error for a failed ``session.connect`` (message already scrubbed).

    libqi reports a refused TCP connection as ``Connect error: 111: Connection refused``, an
    unreachable network as ``Connect error: 113``/``101``, a TLS connection to a plain-TCP server
    as ``Connect error: 1: stream truncated`` (measured against the stand-in), and a server-side
    login failure with ``Authentication failed[: reason]`` (libqi ``Server::handleCapabilities``).
    """
    low = message.lower()
    if "auth" in low:
        return LoginRefused(
            f"the robot at {url.address} refused the login for user "
            f"{url.user or 'nao'!r} ({message}); check the password"
        )
    hint = ""
    tls_words = ("ssl", "handshake", "certificate", "stream truncated")
    if url.protocol == "tcps" and any(w in low for w in tls_words):
        hint = "; a NAOqi 2.5 robot listens on naoqi+tcp://HOST:9559 without TLS"
    elif url.protocol == "tcp" and url.port == 9559:
        hint = "; a NAOqi 2.9 robot listens on naoqi://nao:PASSWORD@HOST (tcps, 9503)"
    return RobotUnreachable(f"cannot reach the robot at {url.address} over {url.protocol} ({message}){hint}")


@dataclass
class EventSubscription:
    """One bridged ALMemory event: the remote subscriber object and the signal link."""

    key: str
    subscriber: Any
    link: int


class QiBridge:
    """One libqi session to a robot, driven from an asyncio event loop (see module docs)."""

    def __init__(self, *, call_timeout_s: float = 5.0) -> None:
        self.call_timeout_s = call_timeout_s
        self.url: RobotUrl | None = None
        self.disconnected = asyncio.Event()
        self.disconnect_reason = ""
        self._qi: Any = None
        self._session: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._services: dict[str, Any] = {}
        self._subs: list[EventSubscription] = []
        self._pending: set[asyncio.Future[Any]] = set()
        self._listeners: list[Callable[[str], None]] = []
        self._closing = False
        self._disc_link: int | None = None

    # ------------------------------------------------------------------ connection
    @property
    def connected(self) -> bool:
        return self._session is not None and not self.disconnected.is_set()

    def _secret(self) -> str | None:
        return self.url.password.reveal() if self.url is not None and self.url.password else None

    async def connect(self, url: RobotUrl, *, timeout_s: float) -> None:
        """Connect to ``url`` (with the login for ``naoqi://``); raises a classified error."""
        self._qi = qi = import_qi()
        self._loop = asyncio.get_running_loop()
        self.url = url
        session = qi.Session()
        if url.login:
            assert url.password is not None, "parse_robot_url resolves the password"
            session.setClientAuthenticatorFactory(
                _AuthenticatorFactory(url.user or "nao", url.password.reveal())
            )
        try:
            fut = session.connect(url.qi_url, _async=True)
            await self._await(fut, timeout_s, "connect", "connect")
        except CallTimeout:
            with contextlib.suppress(Exception):
                session.close(_async=True)  # the attempt may still complete later: drop it
            raise RobotUnreachable(
                f"the robot at {url.address} did not answer within {timeout_s:g} s "
                f"(is it on, and on this network?)"
            ) from None
        except RobotCallError as exc:
            raise classify_connect_error(scrub(str(exc), self._secret()), url) from None
        self._session = session
        self._disc_link = session.disconnected.connect(self._on_qi_disconnected)

    def _on_qi_disconnected(self, reason: Any = "") -> None:
        """libqi thread: the session lost its connection."""
        loop = self._loop
        if loop is None or loop.is_closed():
            return
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(self._handle_disconnect, str(reason))

    def _handle_disconnect(self, reason: str) -> None:
        if self.disconnected.is_set():
            return
        self.disconnect_reason = scrub(one_line(reason or "connection lost"), self._secret())
        self.disconnected.set()
        where = self.url.address if self.url is not None else "the robot"
        err = RobotDisconnected(f"lost the connection to the robot at {where} ({self.disconnect_reason})")
        for fut in list(self._pending):
            if not fut.done():
                fut.set_exception(err)
        if self._closing:
            return
        for listener in list(self._listeners):
            try:
                listener(self.disconnect_reason)
            except Exception:  # noqa: BLE001 - a listener must not break the others
                log.exception("disconnect listener failed")

    def on_disconnect(self, listener: Callable[[str], None]) -> None:
        """Call ``listener(reason)`` on the loop when the connection drops (not on close())."""
        self._listeners.append(listener)

    # ------------------------------------------------------------------ futures
    async def _await(self, qfut: Any, timeout_s: float | None, service: str, method: str) -> Any:
        """Await a ``qi.Future`` on the loop, bounded by ``timeout_s`` wall seconds."""
        loop = asyncio.get_running_loop()
        afut: asyncio.Future[Any] = loop.create_future()
        self._pending.add(afut)

        def settle(ok: bool, value: Any) -> None:
            if afut.done():
                return
            if ok:
                afut.set_result(value)
            else:
                afut.set_exception(value)

        def on_done(qf: Any) -> None:  # libqi thread, or inline if already finished
            try:
                if qf.isCanceled():
                    result: tuple[bool, Any] = (False, RobotCallError(f"{service}.{method} was cancelled"))
                elif qf.hasError():
                    result = (False, RobotCallError(one_line(str(qf.error()))))
                else:
                    result = (True, qf.value())
            except Exception as exc:  # noqa: BLE001 - report any binding error on the loop
                result = (False, RobotCallError(one_line(f"{type(exc).__name__}: {exc}")))
            if loop.is_closed():
                return
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(settle, *result)

        qfut.addCallback(on_done)
        bound = self.call_timeout_s if timeout_s is None else timeout_s
        try:
            # asyncio.timeout, not wait_for: on 3.11 wait_for can swallow a cancellation that
            # arrives while the result does (the caller then never stops)
            async with asyncio.timeout(bound):
                return await afut
        except TimeoutError:
            with contextlib.suppress(Exception):
                qfut.cancel()
            raise CallTimeout(
                f"{service}.{method} did not answer within {bound:g} s", service, method, bound
            ) from None
        finally:
            self._pending.discard(afut)

    def _check(self) -> Any:
        if self._session is None:
            raise RobotDisconnected("not connected to a robot")
        if self.disconnected.is_set():
            where = self.url.address if self.url is not None else "the robot"
            raise RobotDisconnected(f"lost the connection to the robot at {where} ({self.disconnect_reason})")
        return self._session

    # ------------------------------------------------------------------ services and calls
    async def service_names(self) -> list[str]:
        """The names of the services registered on the robot's service directory."""
        session = self._check()
        infos = await self._await(session.services(_async=True), None, "ServiceDirectory", "services")
        return [str(i["name"]) for i in infos]

    async def service(self, name: str) -> Any:
        """The proxy of service ``name`` (cached)."""
        proxy = self._services.get(name)
        if proxy is None:
            session = self._check()
            proxy = await self._await(session.service(name, _async=True), None, name, "<service>")
            self._services[name] = proxy
        return proxy

    async def call(self, service: str, method: str, *args: Any, timeout_s: float | None = None) -> Any:
        """``service.method(*args)`` on the robot; positional arguments only (libqi's rule)."""
        proxy = await self.service(service)
        self._check()
        try:
            bound = getattr(proxy, method)
        except AttributeError:
            raise RobotCallError(
                f"{service} has no method {method!r} on this robot (another NAOqi version?)"
            ) from None
        try:
            qfut = bound(*args, _async=True)
        except RuntimeError as exc:  # argument types rejected before sending, or not connected
            if self.disconnected.is_set() or "not connected" in str(exc).lower():
                self._check()
            raise RobotCallError(f"{service}.{method}: {scrub(one_line(str(exc)), self._secret())}") from None
        try:
            return await self._await(qfut, timeout_s, service, method)
        except RobotCallError as exc:
            msg = scrub(str(exc), self._secret())
            if self.disconnected.is_set() or any(m in msg.lower() for m in CONNECTION_LOST):
                # the pending call's error can overtake session.disconnected: give it a moment
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(0.5):
                        await self.disconnected.wait()
                self._check()  # RobotDisconnected with the session's reason
                where = self.url.address if self.url is not None else "the robot"
                raise RobotDisconnected(f"lost {service} on the robot at {where} ({msg})") from None
            raise RobotCallError(f"{service}.{method} failed on the robot: {msg}") from None

    async def subscribe(self, key: str, handler: EventHandler) -> EventSubscription:
        """Bridge ALMemory event ``key``: ``handler(value)`` runs on the loop for every event."""
        memory = await self.service("ALMemory")
        sub = await self._await(memory.subscriber(key, _async=True), None, "ALMemory", "subscriber")
        loop = asyncio.get_running_loop()

        def on_event(value: Any) -> None:  # libqi thread
            if loop.is_closed():
                return
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(handler, value)

        link = await self._await(
            sub.signal.connect(on_event, _async=True), None, "ALMemory", f"subscriber({key}).signal.connect"
        )
        entry = EventSubscription(key=key, subscriber=sub, link=int(link))
        self._subs.append(entry)
        return entry

    async def unsubscribe_all(self) -> None:
        """Disconnect every bridged event (best effort, bounded)."""
        subs, self._subs = self._subs, []
        if not self.connected:
            return
        for s in subs:
            with contextlib.suppress(Exception):
                await self._await(
                    s.subscriber.signal.disconnect(s.link, _async=True),
                    2.0,
                    "ALMemory",
                    f"subscriber({s.key}).signal.disconnect",
                )

    async def close(self) -> None:
        """Unsubscribe and close the session (bounded; never raises)."""
        self._closing = True
        with contextlib.suppress(Exception):
            await self.unsubscribe_all()
        session, self._session = self._session, None
        self._services.clear()
        if session is None:
            return
        with contextlib.suppress(Exception):
            if self._disc_link is not None:
                session.disconnected.disconnect(self._disc_link)
        t0 = time.monotonic()
        with contextlib.suppress(Exception):
            await self._await(session.close(_async=True), 3.0, "session", "close")
        log.debug("libqi session closed in %.3f s", time.monotonic() - t0)

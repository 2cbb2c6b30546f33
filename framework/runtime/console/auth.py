"""Who may open the console: loopback by default, a token everywhere else.

* **Bind address.** The console binds to ``127.0.0.1``. Binding to any other address needs a
  token (:func:`resolve_token`): the one given, else the first line of ``token_file``, else
  ``$HRI_CONSOLE_TOKEN``, else a fresh random one that the host prints once (as the URL to
  open). A token can also be required on loopback (other users of a shared machine reach it).
* **Token check** (:class:`AccessMiddleware`) on every HTTP request and on the WebSocket
  handshake, in constant time (:func:`hmac.compare_digest`). The token is taken from an
  ``Authorization: Bearer`` header, the console's cookie, or a ``?token=`` query parameter.
  Opening ``/?token=...`` sets the cookie (HttpOnly, SameSite=Strict) and redirects to ``/``,
  so the token leaves the address bar and the history. No token: 401; a wrong one: 403; the
  page explains what to do and has a field to paste the token.
* **Host header** (DNS rebinding): a request whose ``Host`` is not the bound address (or
  ``localhost`` / ``127.0.0.1`` / ``[::1]`` for loopback, or an allowed extra name) gets 421.
  A console bound to ``0.0.0.0`` / ``::`` accepts any Host (the token protects it).
* **Origin** (cross-site WebSocket hijacking): a WebSocket whose ``Origin`` is not the page's
  own origin is refused, so a web page the operator happens to visit cannot drive the robot.
"""

from __future__ import annotations

import hmac
import html
import ipaddress
import json
import os
import secrets
from collections.abc import Iterable
from dataclasses import dataclass
from http.cookies import SimpleCookie
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import parse_qsl, urlencode, urlsplit

from framework.core.errors import ConfigError

if TYPE_CHECKING:
    from starlette.types import ASGIApp, Receive, Scope, Send

TOKEN_ENV = "HRI_CONSOLE_TOKEN"
LOOPBACK_NAMES: frozenset[str] = frozenset({"127.0.0.1", "localhost", "::1"})
#: Tokens shorter than this are refused (a guessable token is no protection).
MIN_TOKEN_CHARS = 16


class TokenError(ConfigError):
    """A token that cannot be used (empty, too short, unreadable file)."""


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback IP addresses (127.0.0.0/8, ::1)."""
    h = host.strip("[]")
    if h in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def is_wildcard(host: str) -> bool:
    return host.strip("[]") in ("0.0.0.0", "::", "")


@dataclass(frozen=True)
class ConsoleToken:
    """The console's access token and where it comes from."""

    value: str | None
    generated: bool = False
    #: Where a given token comes from, as a banner says it: ``$HRI_CONSOLE_TOKEN``, ``the file
    #: FILE``, ``the console's configuration``; "" for a generated one or none.
    origin: str = ""


def resolve_token(
    host: str,
    token: str | None = None,
    token_file: Path | str | None = None,
    require: bool | None = None,
    env: dict[str, str] | None = None,
) -> ConsoleToken:
    """The token of a console bound to ``host``: ``token``, else the first line of
    ``token_file``, else ``$HRI_CONSOLE_TOKEN``, else (when one is needed) a new one.

    ``require``: None means "only when ``host`` is not ``127.0.0.1`` / ``localhost`` /
    ``::1``"; True requires a token on loopback too; False is refused off loopback.
    """
    environ = os.environ if env is None else env
    needed = require if require is not None else host.strip("[]") not in LOOPBACK_NAMES
    if require is False and host.strip("[]") not in LOOPBACK_NAMES:
        raise TokenError(f"binding the console to {host} requires a token")
    value, source, origin = token, "the console token", "the console's configuration"
    if value is None and token_file is not None:
        try:
            lines = Path(token_file).read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else "not a text file"
            raise TokenError(f"{token_file}: cannot read the console token: {why}") from None
        value, source = (lines[0].strip() if lines else ""), f"{token_file}: the console token"
        origin = f"the file {token_file}"
    if value is None and environ.get(TOKEN_ENV):
        value, source = environ[TOKEN_ENV].strip(), f"the console token in ${TOKEN_ENV}"
        origin = f"${TOKEN_ENV}"
    if value is None:
        if not needed:
            return ConsoleToken(None)
        return ConsoleToken(secrets.token_urlsafe(24), generated=True)
    if len(value) < MIN_TOKEN_CHARS or any(c.isspace() for c in value):
        raise TokenError(f"{source} must be at least {MIN_TOKEN_CHARS} characters without spaces")
    return ConsoleToken(value, origin=origin)


@dataclass(frozen=True)
class AccessPolicy:
    """What :class:`AccessMiddleware` checks."""

    token: str | None
    #: Lower-case ``host`` or ``host:port`` values accepted in the Host header; None: any.
    allowed_hosts: frozenset[str] | None
    cookie_name: str = "hri_console"

    @classmethod
    def for_bind(
        cls, host: str, port: int, token: str | None, extra_hosts: Iterable[str] = ()
    ) -> AccessPolicy:
        """The policy of a console bound to ``host:port``."""
        if is_wildcard(host):
            allowed = None
        else:
            names = {host.strip("[]").lower(), *(h.lower() for h in extra_hosts)}
            if is_loopback(host):
                names |= LOOPBACK_NAMES
            hosts: set[str] = set()
            for n in names:
                shown = f"[{n}]" if ":" in n else n
                hosts |= {shown, f"{shown}:{port}"}
            allowed = frozenset(hosts)
        return cls(token=token, allowed_hosts=allowed, cookie_name=f"hri_console_{port}")

    def check_token(self, supplied: str | None) -> int:
        """200 when no token is needed or ``supplied`` is right, 401 when missing, 403 when wrong."""
        if self.token is None:
            return 200
        if not supplied:
            return 401
        return 200 if hmac.compare_digest(supplied.encode("utf-8"), self.token.encode("utf-8")) else 403


def _headers(scope: Scope) -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in scope.get("headers", []):
        out.setdefault(k.decode("latin-1").lower(), v.decode("latin-1"))
    return out


_PAGE = """<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<meta name="viewport" content="width=device-width, initial-scale=1"><link rel="icon" href="data:,">
<style>body{{font:16px/1.5 system-ui,sans-serif;max-width:40rem;margin:4rem auto;padding:0 1rem;
color:#1d2433}}
h1{{font-size:1.4rem}} .code{{font-weight:600;color:#b42318}} input{{font:inherit;padding:.4rem;width:22rem}}
button{{font:inherit;padding:.4rem .9rem}}</style></head>
<body><h1><span class="code">{code}</span> {title}</h1><p id="auth-message">{message}</p>
<form method="get" action="/"><label>Token <input name="token" autocomplete="off" autofocus></label>
<button type="submit">Open the console</button></form></body></html>"""

#: The refusal page's own policy: its inline style, no script at all.
_PAGE_POLICY = (
    b"default-src 'none'; style-src 'unsafe-inline'; img-src data:; form-action 'self'; "
    b"frame-ancestors 'none'"
)

_MESSAGES = {
    401: (
        "Token required",
        "This operator console needs its access token. Open the address printed "
        "by <code>hri run --console</code> or <code>hri console</code> (it ends in "
        "<code>?token=…</code>) or paste the token below.",
    ),
    403: (
        "Wrong token",
        "The token does not match this console's token (a restarted run prints a new "
        "one unless it was given with a file or the environment). Paste the right token.",
    ),
    421: (
        "Wrong host",
        "This console does not answer to this host name (protection against DNS "
        "rebinding). Use the address printed by <code>hri run --console</code> or "
        "<code>hri console</code>.",
    ),
}


class AccessMiddleware:
    """Enforces an :class:`AccessPolicy` on HTTP requests and WebSocket handshakes."""

    def __init__(self, app: ASGIApp, policy: AccessPolicy) -> None:
        self.app = app
        self.policy = policy

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        host = headers.get("host", "").lower()
        pol = self.policy
        if pol.allowed_hosts is not None and host not in pol.allowed_hosts:
            await self._deny(scope, receive, send, 421, headers)
            return
        if scope["type"] == "websocket":
            origin = headers.get("origin")
            if origin is not None:
                parts = urlsplit(origin)
                if parts.scheme not in ("http", "https") or parts.netloc.lower() != host:
                    await self._deny(scope, receive, send, 403, headers)
                    return
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1"), keep_blank_values=True))
        supplied, source = self._supplied(headers, query)
        status = pol.check_token(supplied)
        if status != 200:
            await self._deny(scope, receive, send, status, headers)
            return
        if (
            pol.token is not None
            and source == "query"
            and scope["type"] == "http"
            and scope.get("method") == "GET"
            and not scope.get("path", "/").startswith("/api/")
        ):
            await self._login_redirect(scope, send, query)
            return
        await self.app(scope, receive, send)

    def _supplied(self, headers: dict[str, str], query: dict[str, str]) -> tuple[str | None, str]:
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip(), "header"
        if "token" in query:
            return query["token"], "query"
        cookie = headers.get("cookie")
        if cookie:
            jar: SimpleCookie = SimpleCookie()
            try:
                jar.load(cookie)
            except Exception:  # noqa: BLE001 - a malformed cookie header is no token
                return None, ""
            morsel = jar.get(self.policy.cookie_name)
            if morsel is not None:
                return morsel.value, "cookie"
        return None, ""

    async def _login_redirect(self, scope: Scope, send: Send, query: dict[str, str]) -> None:
        rest = urlencode({k: v for k, v in query.items() if k != "token"})
        location = scope.get("path", "/") + (f"?{rest}" if rest else "")
        cookie = f"{self.policy.cookie_name}={self.policy.token}; HttpOnly; SameSite=Strict; Path=/"
        await send(
            {
                "type": "http.response.start",
                "status": 303,
                "headers": [
                    (b"location", location.encode("latin-1")),
                    (b"set-cookie", cookie.encode("latin-1")),
                    (b"cache-control", b"no-store"),
                    (b"referrer-policy", b"no-referrer"),
                    (b"content-length", b"0"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": b""})

    async def _deny(
        self, scope: Scope, receive: Receive, send: Send, status: int, headers: dict[str, str]
    ) -> None:
        title, message = _MESSAGES.get(status, ("Forbidden", "Access denied."))
        if scope["type"] == "websocket":
            if "websocket.http.response" in scope.get("extensions", {}):
                body = json.dumps({"error": title, "status": status}).encode()
                await send(
                    {
                        "type": "websocket.http.response.start",
                        "status": status,
                        "headers": [
                            (b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                        ],
                    }
                )
                await send({"type": "websocket.http.response.body", "body": body})
            else:
                await send({"type": "websocket.close", "code": 1008, "reason": title})
            return
        api = scope.get("path", "").startswith("/api/")
        wants_html = "text/html" in headers.get("accept", "") and not api
        out: list[tuple[bytes, bytes]] = [(b"cache-control", b"no-store")]
        if wants_html:
            body = _PAGE.format(code=status, title=html.escape(title), message=message).encode()
            out += [
                (b"content-type", b"text/html; charset=utf-8"),
                (b"content-security-policy", _PAGE_POLICY),
            ]
        else:
            body = json.dumps({"error": title, "status": status}).encode()
            out.append((b"content-type", b"application/json"))
        out.append((b"content-length", str(len(body)).encode()))
        if status == 401:
            out.append((b"www-authenticate", b'Bearer realm="hri-console"'))
        await send({"type": "http.response.start", "status": status, "headers": out})
        await send({"type": "http.response.body", "body": body})

"""Robot URLs: where the robot is, which protocol, and how to log in.

Accepted forms::

    naoqi://nao:PASSWORD@192.168.1.10          NAOqi 2.9: tcps, port 9503, login (user ``nao``)
    naoqi://nao@192.168.1.10:9503              the same, password from a file or the environment
    naoqi://192.168.1.10?password_file=pw.txt  user ``nao``, password from a file
    naoqi+tcp://192.168.1.10                   NAOqi 2.5 (and 2.8 on NAO): tcp, port 9559, no login
    naoqi+tcp://127.0.0.1:37001                a stand-in robot (``hri robot serve``)

The password is taken from, in this order: the URL, ``password_file`` (the URL's query or the
``password_file`` argument, i.e. ``hri run --robot-password-file``), the environment variable
:data:`PASSWORD_ENV` (``HRI_ROBOT_PASSWORD``). A password file holds the password on its first
line, or - the ``qilaunch`` auth-file format of libqi-python's
``examples/authentication_with_application.py`` - the user on the first line and the password on
the second.

Parsing rules that keep a pasted password intact: the user information is everything before
the **last** ``@``, so a password may contain ``/ ? # : @``; a trailing ``?key=value`` is only
taken as the query when ``key`` is a known option. Percent-encoding is decoded (``%25`` is
``%``).

Secrecy: the password is held in a :class:`Secret` (whose ``repr``/``str`` are ``***``);
``str(url)`` masks it; and no error message ever quotes the input URL, its port text or any part
of the user information - only the problem and the expected form, plus the host once it has
validated as a host name or address.
"""

from __future__ import annotations

import ipaddress
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

from framework.robots.naoqi.errors import PasswordMissing, RobotUrlError

#: Environment variable holding the robot's password (NAOqi 2.9 login).
PASSWORD_ENV = "HRI_ROBOT_PASSWORD"

EXPECTED = (
    "expected naoqi://[nao[:PASSWORD]@]HOST[:PORT][?password_file=FILE] (NAOqi 2.9, tcps, "
    "port 9503) or naoqi+tcp://HOST[:PORT] (NAOqi 2.5, tcp, port 9559)"
)

#: scheme -> (libqi protocol, default port, login required)
SCHEMES: dict[str, tuple[str, int, bool]] = {
    "naoqi": ("tcps", 9503, True),
    "naoqi+tcps": ("tcps", 9503, True),
    "naoqi+tcp": ("tcp", 9559, False),
}
QUERY_KEYS = frozenset({"password_file"})
DEFAULT_USER = "nao"

_SCHEME_RE = re.compile(r"[a-z][a-z0-9+.-]{0,15}")
_USER_RE = re.compile(r"[A-Za-z0-9._-]{1,64}")
_HOSTNAME_RE = re.compile(
    r"(?=.{1,253}$)[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
    r"(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*"
)
_QUERY_RE = re.compile(r"(?:[a-z_]{1,32}=[^&]*)(?:&[a-z_]{1,32}=[^&]*)*")


class Secret:
    """A string that does not show itself: ``repr`` and ``str`` give ``***``."""

    __slots__ = ("_value",)

    def __init__(self, value: str) -> None:
        self._value = value

    def reveal(self) -> str:
        """The secret itself (only for handing to libqi's authenticator)."""
        return self._value

    def __repr__(self) -> str:
        return "Secret('***')"

    def __str__(self) -> str:
        return "***"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Secret) and other._value == self._value

    def __hash__(self) -> int:
        return hash(("Secret", self._value))

    def __bool__(self) -> bool:
        return bool(self._value)


@dataclass(frozen=True)
class RobotUrl:
    """A parsed robot URL; ``str()`` masks the password, ``qi_url`` is what libqi connects to."""

    scheme: str
    host: str
    port: int
    protocol: str  # "tcp" or "tcps"
    login: bool
    user: str | None = None
    password: Secret | None = field(default=None, compare=False)

    @property
    def qi_url(self) -> str:
        """The libqi endpoint, e.g. ``tcps://192.168.1.10:9503`` (never contains the password)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.protocol}://{host}:{self.port}"

    @property
    def address(self) -> str:
        """``host:port``, for messages."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{host}:{self.port}"

    def __str__(self) -> str:
        auth = ""
        if self.user is not None:
            auth = self.user + (":***" if self.password is not None else "") + "@"
        return f"{self.scheme}://{auth}{self.address}"

    def __repr__(self) -> str:
        return f"RobotUrl({str(self)!r})"


def _fail(problem: str) -> RobotUrlError:
    return RobotUrlError(f"bad robot URL: {problem}; {EXPECTED}")


def _split_query(rest: str) -> tuple[str, dict[str, str]]:
    """Split a trailing ``?key=value&...`` off ``rest`` when every key is a known option."""
    q = rest.rfind("?")
    if q < 0:
        return rest, {}
    candidate = rest[q + 1 :]
    if not _QUERY_RE.fullmatch(candidate):
        return rest, {}
    pairs = [p.split("=", 1) for p in candidate.split("&")]
    if not all(k in QUERY_KEYS for k, _ in pairs):
        unknown = sorted({k for k, _ in pairs if k not in QUERY_KEYS})
        raise _fail(f"unknown option(s) {', '.join(unknown)} (known: {', '.join(sorted(QUERY_KEYS))})")
    return rest[:q], {k: unquote(v) for k, v in pairs}


def _parse_host_port(hostport: str, default_port: int, has_at: bool) -> tuple[str, int]:
    if hostport.endswith("/"):
        hostport = hostport[:-1]
    if not hostport:
        raise _fail("no host")
    port_text: str | None = None
    if hostport.startswith("["):
        end = hostport.find("]")
        if end < 0:
            raise _fail("unclosed '[' in the host")
        host, tail = hostport[1:end], hostport[end + 1 :]
        if tail:
            if not tail.startswith(":"):
                raise _fail("unexpected text after the IPv6 address")
            port_text = tail[1:]
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise _fail("the bracketed host is not an IPv6 address") from None
    else:
        host, sep, tail = hostport.rpartition(":")
        if not sep:
            host = hostport
        else:
            port_text = tail
        if not host:
            raise _fail("no host")
        if not (_HOSTNAME_RE.fullmatch(host) or _is_ipv4(host)):
            raise _fail("the host is not a host name or IPv4 address (a path or a second '@'?)")
    if port_text is None:
        return host, default_port
    if not port_text:
        raise _fail("empty port after ':'")
    if not port_text.isdigit() or len(port_text) > 5:
        hint = "" if has_at else " (a password without '@HOST' after it?)"
        raise _fail(f"the port must be a number 1..65535{hint}")
    port = int(port_text)
    if not 1 <= port <= 65535:
        raise _fail("the port must be a number 1..65535")
    return host, port


def _is_ipv4(host: str) -> bool:
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        return False
    return True


def read_password_file(path: str | Path) -> tuple[str | None, str]:
    """``(user or None, password)`` from a password file (see module docs).

    Raises :class:`RobotUrlError` (naming the path, never its content) when the file is missing,
    unreadable, empty, or readable by other users.
    """
    p = Path(path).expanduser()
    try:
        st = p.stat()
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RobotUrlError(f"robot password file {str(p)!r} does not exist") from None
    except OSError as exc:
        raise RobotUrlError(f"robot password file {str(p)!r} cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise RobotUrlError(f"robot password file {str(p)!r} is not UTF-8 text") from None
    if st.st_mode & 0o077 and os.name == "posix":
        raise RobotUrlError(
            f"robot password file {str(p)!r} is readable by other users; restrict it with: chmod 600 {p}"
        )
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise RobotUrlError(f"robot password file {str(p)!r} is empty")
    if len(lines) >= 2:
        return lines[0], lines[1]
    return None, lines[0]


def parse_robot_url(
    url: str, *, password_file: str | Path | None = None, environ: Mapping[str, str] | None = None
) -> RobotUrl:
    """Parse a ``--robot`` URL and resolve its password (see the module docs for the forms).

    ``password_file`` (``hri run --robot-password-file``) overrides the URL's ``?password_file=``; ``environ``
    defaults to :data:`os.environ`. Raises :class:`RobotUrlError` with a one-line message that
    never contains the password.
    """
    env = os.environ if environ is None else environ
    if not isinstance(url, str) or not url.strip():
        raise _fail("empty URL")
    text = url.strip()
    scheme_part, sep, rest = text.partition("://")
    if not sep:
        raise _fail("no scheme (naoqi:// or naoqi+tcp://)")
    scheme = scheme_part.lower()
    if scheme not in SCHEMES:
        shown = f" {scheme!r}" if _SCHEME_RE.fullmatch(scheme) else ""
        raise _fail(f"unknown scheme{shown}")
    protocol, default_port, login = SCHEMES[scheme]
    rest, query = _split_query(rest)
    at = rest.rfind("@")
    userinfo: str | None = rest[:at] if at >= 0 else None
    hostport = rest[at + 1 :] if at >= 0 else rest
    if userinfo is None and ("/" in hostport.rstrip("/") or "#" in hostport):
        raise _fail("a path or fragment is not supported")
    host, port = _parse_host_port(hostport, default_port, at >= 0)
    user: str | None = None
    password: str | None = None
    if userinfo is not None:
        if not login:
            raise _fail(
                f"{scheme}:// connects without a login; remove the user information "
                f"(or use naoqi:// for NAOqi 2.9)"
            )
        raw_user, has_pw, raw_pw = userinfo.partition(":")
        user = unquote(raw_user)
        if not _USER_RE.fullmatch(user):
            raise _fail("the user name may only contain letters, digits, '.', '_' and '-'")
        if has_pw:
            password = unquote(raw_pw)
            if not password:
                raise _fail("empty password after 'user:'")
    file_arg = password_file if password_file is not None else query.get("password_file")
    if not login:
        if file_arg is not None:
            raise _fail(f"{scheme}:// connects without a login; a password file is not used")
        return RobotUrl(scheme=scheme, host=host, port=port, protocol=protocol, login=False)
    if password is None and file_arg is not None:
        file_user, password = read_password_file(file_arg)
        if file_user is not None:
            if user is not None and user != file_user:
                raise RobotUrlError("the robot password file names a different user than the URL")
            user = file_user
    if password is None:
        password = env.get(PASSWORD_ENV) or None
    if password is None:
        raise PasswordMissing(
            f"no password for the robot login: give it in the URL "
            f"(naoqi://nao:PASSWORD@HOST), in a password file "
            f"(naoqi://nao@HOST?password_file=FILE) or in ${PASSWORD_ENV}"
        )
    return RobotUrl(
        scheme=scheme,
        host=host,
        port=port,
        protocol=protocol,
        login=True,
        user=user or DEFAULT_USER,
        password=Secret(password),
    )

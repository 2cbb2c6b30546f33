"""Broker URLs: where the MQTT broker is and how to log in.

Accepted forms::

    mqtt://host                       plain TCP, port 1883
    mqtt://host:1884                  explicit port
    mqtt://user:secret@host:1883      username and password (percent-encoded: p%40ss -> p@ss)
    mqtts://host                      TLS, port 8883, server certificate checked against the
                                      system's CA store
    mqtts://host?ca=/etc/lab/ca.pem&cert=client.pem&key=client.key
                                      TLS with a lab CA and a client certificate
    mqtts://host?insecure=1           TLS without checking the server's host name (self-signed
                                      lab brokers; never on an open network)

An empty host means ``localhost``. A path (``mqtt://host/prefix``) is not accepted: the topic
prefix is a separate option. Anything else raises a one-line
:class:`~framework.core.errors.ConfigError` that names the expected form; an error never shows any
part of the user name or password (the URL is shown with ``***`` up to its last ``@``), and
``str(url)`` masks the password.

The password can also come from elsewhere than the URL - a command line is visible to every
user of the machine (``ps``): ``parse_broker_url(url, password=...)`` takes it, e.g. from
:func:`read_password_file`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

from framework.core.errors import ConfigError

EXPECTED = "expected mqtt://[user[:password]@]host[:port] or mqtts://... (TLS)"
DEFAULT_PORTS = {"mqtt": 1883, "mqtts": 8883}
_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off", ""}
_QUERY_KEYS = {
    "ca": "ca_file",
    "cafile": "ca_file",
    "cert": "cert_file",
    "certfile": "cert_file",
    "key": "key_file",
    "keyfile": "key_file",
    "insecure": "insecure",
}


@dataclass(frozen=True)
class BrokerUrl:
    """A parsed broker URL; ``str()`` shows it with the password masked."""

    host: str = "localhost"
    port: int = 1883
    username: str | None = None
    password: str | None = None
    tls: bool = False
    ca_file: str | None = None
    cert_file: str | None = None
    key_file: str | None = None
    insecure: bool = False

    @property
    def scheme(self) -> str:
        return "mqtts" if self.tls else "mqtt"

    def __str__(self) -> str:
        auth = ""
        if self.username is not None:
            auth = self.username + (":***" if self.password is not None else "") + "@"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme}://{auth}{host}:{self.port}"

    def __repr__(self) -> str:
        return f"BrokerUrl({str(self)!r})"

    @property
    def address(self) -> str:
        """``host:port``, for messages."""
        return f"{self.host}:{self.port}"


def _bool(value: str, shown: str) -> bool:
    v = value.strip().lower()
    if v in _TRUE:
        return True
    if v in _FALSE:
        return False
    raise ConfigError(f"malformed broker URL {shown}: insecure={value!r} must be 1/0 or true/false")


def _shown(text: str, hide_port: bool = False) -> str:
    """What an error message may show of a URL: never any part of its user info.

    Only the scheme, ``***@`` for the user info (everything up to the *last* ``@``), the host if
    it is made of host-name characters (letters, digits, ``.``, ``-``, ``_``, or a bracketed IPv6
    address) and a numeric port; anything else is ``...``. A password that was not
    percent-encoded may hold ``/``, ``?``, ``#``, ``:`` or ``@`` that a URL parser takes for the
    end of the user info, the port or the path, so no such part is ever echoed. Without an ``@``
    (``mqtt://robot:secret``: a user and password without the host) and with ``hide_port``, the
    port is ``***`` too.
    """
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "", text
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9+.\-]*", scheme or "x"):
        scheme = "..."
    at = rest.rfind("@")
    userinfo = "***@" if at >= 0 else ""
    rest = rest[at + 1 :]
    m = re.match(r"(\[[0-9A-Fa-f:.]*\]|[A-Za-z0-9._\-]*)(:([0-9]*))?", rest)
    assert m is not None  # the pattern matches the empty string
    host, colon, port = m.group(1), m.group(2), m.group(3)
    shown = host
    if colon:
        shown += ":***" if hide_port or at < 0 or not port else f":{port}"
    if rest[m.end() :]:
        shown += "..."
    return repr(scheme + sep + userinfo + shown)


def parse_broker_url(
    url: str,
    *,
    ca_file: str | Path | None = None,
    cert_file: str | Path | None = None,
    key_file: str | Path | None = None,
    insecure: bool | None = None,
    password: str | None = None,
) -> BrokerUrl:
    """Parse ``url``; keyword options override the URL's TLS query parameters.

    ``password`` is the password from elsewhere than the URL (a file, an environment
    variable): it needs a user name in the URL and must not be given twice. Passing any TLS
    option (``ca_file``, ``cert_file``, ``key_file``) with an ``mqtt://`` URL is an error, since
    it would silently be ignored. Files must exist. No error message shows any part of the
    URL's user name or password.
    """
    if not isinstance(url, str) or not url.strip():
        raise ConfigError(f"empty broker URL; {EXPECTED}")
    text = url.strip()
    shown = _shown(text)

    def bad(why: str, where: str = shown) -> ConfigError:
        return ConfigError(f"malformed broker URL {where}: {why}; {EXPECTED}")

    if "://" not in text:
        raise bad("no scheme")
    try:
        parts = urlsplit(text)
    except ValueError:  # e.g. an unclosed '[' ; its message may quote the URL
        raise bad("unclosed '[' or bad characters in the host part (IPv6 addresses go in [...])") from None
    scheme = parts.scheme.lower()
    if scheme not in DEFAULT_PORTS:
        raise bad(f"unknown scheme {parts.scheme!r}")
    after_host = text.partition("://")[2][len(parts.netloc) :]
    if "@" in after_host:
        raise bad(
            "'/', '?', '#' and '@' in a user name, password or option must be percent-encoded "
            "(%2F, %3F, %23, %40)"
        )
    if parts.path not in ("", "/"):
        raise bad(
            "a path after the host is not supported (the topic prefix is a separate option; a "
            "password with '/' must be percent-encoded as %2F)"
        )
    if parts.fragment:
        raise bad("unexpected '#...' after the host (a password with '#' must be percent-encoded as %23)")
    netloc_host = parts.netloc.rpartition("@")[2]
    if netloc_host.startswith("[") and "]" not in netloc_host:
        raise bad("unclosed '[' in host")
    try:
        port = parts.port
    except ValueError:
        raise bad("the port must be a number 1..65535", _shown(text, hide_port=True)) from None
    host = parts.hostname or "localhost"
    if any(c in host for c in " /\\?#@") or not host.isprintable():
        raise bad(f"bad host {host!r}")
    if port == 0:
        raise bad("the port must be a number 1..65535")
    if netloc_host.endswith(":") and port is None:
        raise bad("empty port")
    username = unquote(parts.username) if parts.username is not None else None
    url_password = unquote(parts.password) if parts.password is not None else None
    if username == "" and url_password is not None:
        raise bad("a password needs a user name")
    result = BrokerUrl(
        host=host,
        port=port or DEFAULT_PORTS[scheme],
        username=username or None,
        password=url_password,
        tls=scheme == "mqtts",
    )
    # TLS options from the query string, then from keywords.
    opts: dict[str, object] = {}
    if parts.query:
        for key, values in parse_qs(parts.query, keep_blank_values=True, strict_parsing=False).items():
            field = _QUERY_KEYS.get(key.lower())
            if field is None:
                raise ConfigError(
                    f"malformed broker URL {shown}: unknown option {key!r} (known: ca, cert, key, insecure)"
                )
            value = values[-1]
            opts[field] = _bool(value, shown) if field == "insecure" else unquote(value)
    return _with(result, opts, shown, ca_file, cert_file, key_file, insecure, password)


def with_options(
    url: BrokerUrl,
    *,
    ca_file: str | Path | None = None,
    cert_file: str | Path | None = None,
    key_file: str | Path | None = None,
    insecure: bool | None = None,
    password: str | None = None,
) -> BrokerUrl:
    """``url`` with TLS options and a password from elsewhere, checked as :func:`parse_broker_url` does."""
    opts: dict[str, object] = {
        "ca_file": url.ca_file,
        "cert_file": url.cert_file,
        "key_file": url.key_file,
        "insecure": url.insecure,
    }
    return _with(url, opts, repr(str(url)), ca_file, cert_file, key_file, insecure, password)


def _with(
    result: BrokerUrl,
    opts: dict[str, object],
    shown: str,
    ca_file: str | Path | None,
    cert_file: str | Path | None,
    key_file: str | Path | None,
    insecure: bool | None,
    password: str | None,
) -> BrokerUrl:
    for name, given in (("ca_file", ca_file), ("cert_file", cert_file), ("key_file", key_file)):
        if given is not None:
            opts[name] = str(given)
    if insecure is not None:
        opts["insecure"] = bool(insecure)
    if password is not None:
        if result.password is not None:
            raise ConfigError(f"broker URL {shown} has a password, and another one was given: give it once")
        if result.username is None:
            raise ConfigError(f"broker URL {shown}: a password needs a user name (mqtt://USER@host)")
        opts["password"] = password
    if not result.tls and any(opts.get(f) for f in ("ca_file", "cert_file", "key_file", "insecure")):
        raise ConfigError(f"broker URL {shown}: TLS options need an mqtts:// URL")
    for name in ("ca_file", "cert_file", "key_file"):
        path = opts.get(name)
        if path is not None and not Path(str(path)).is_file():
            raise ConfigError(f"broker URL {shown}: {name.replace('_', ' ')} {path!r} does not exist")
    if opts.get("key_file") and not opts.get("cert_file"):
        raise ConfigError(f"broker URL {shown}: a client key needs a client certificate (cert=...)")
    return replace(result, **opts)  # type: ignore[arg-type]


def read_password_file(path: str | Path) -> str:
    """The broker password in ``path``: its first line, without the line end.

    Errors name the file, never its content."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"password file {p}: {exc.strerror or 'cannot be read'}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"password file {p}: not UTF-8 text") from None
    line = text.split("\n", 1)[0].rstrip("\r")
    if not line:
        raise ConfigError(f"password file {p}: the first line is empty (expected the password)")
    return line

"""Broker URL parsing: defaults, credentials, TLS options, one-line errors."""

from __future__ import annotations

import string
from pathlib import Path
from urllib.parse import quote

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from framework.core.errors import ConfigError
from framework.mqtt.broker_url import BrokerUrl, parse_broker_url, read_password_file, with_options


@pytest.mark.parametrize(
    ("url", "host", "port", "user", "password", "tls"),
    [
        ("mqtt://localhost", "localhost", 1883, None, None, False),
        ("mqtt://broker.lab:1884", "broker.lab", 1884, None, None, False),
        ("mqtt://robot:s3cret@10.0.0.5:1999", "10.0.0.5", 1999, "robot", "s3cret", False),
        ("mqtt://robot@host", "host", 1883, "robot", None, False),
        ("mqtt://u%40lab:p%3Ass%40@host", "host", 1883, "u@lab", "p:ss@", False),
        ("mqtts://host", "host", 8883, None, None, True),
        ("mqtts://host:9000", "host", 9000, None, None, True),
        ("mqtt://", "localhost", 1883, None, None, False),
        ("mqtt://:1999", "localhost", 1999, None, None, False),
        ("mqtt://[::1]:1883", "::1", 1883, None, None, False),
        ("  MQTT://Host:1883/  ", "host", 1883, None, None, False),
    ],
)
def test_valid_urls(
    url: str, host: str, port: int, user: str | None, password: str | None, tls: bool
) -> None:
    u = parse_broker_url(url)
    assert (u.host, u.port, u.username, u.password, u.tls) == (host, port, user, password, tls)


def test_password_is_never_shown() -> None:
    u = parse_broker_url("mqtt://robot:hunter2@host:1883")
    assert "hunter2" not in str(u) and "hunter2" not in repr(u)
    assert str(u) == "mqtt://robot:***@host:1883"
    with pytest.raises(ConfigError) as err:
        parse_broker_url("mqtt://robot:hunter2@host:notaport")
    assert "hunter2" not in str(err.value)


@pytest.mark.parametrize(
    ("url", "fragment"),
    [
        ("", "empty broker URL"),
        ("localhost:1883", "no scheme"),
        ("http://host", "unknown scheme 'http'"),
        ("tcp://host:1883", "unknown scheme"),
        ("mqtt://host:abc", "the port must be a number 1..65535"),
        ("mqtt://host:99999", "the port must be a number 1..65535"),
        ("mqtt://host:0", "the port must be a number 1..65535"),
        ("mqtt://host:", "empty port"),
        ("mqtt://host/hri", "path"),
        ("mqtt://:pw@host", "a password needs a user name"),
        ("mqtt://[::1", "IPv6"),
        ("mqtt://robot:pa/ss@host:1883", "must be percent-encoded"),
        ("mqtts://host?colour=blue", "unknown option 'colour'"),
        ("mqtts://host?insecure=maybe", "insecure"),
        ("mqtt://host?insecure=1", "TLS options need an mqtts:// URL"),
        ("mqtts://host?ca=/no/such/ca.pem", "does not exist"),
    ],
)
def test_malformed_urls_give_one_line(url: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_broker_url(url)
    message = str(err.value)
    assert fragment in message
    assert "\n" not in message


def test_malformed_message_names_the_expected_form() -> None:
    with pytest.raises(ConfigError, match=r"expected mqtt://\[user\[:password\]@\]host\[:port\]"):
        parse_broker_url("mqtt://host:abc")


def test_tls_options_from_query_and_keywords(tmp_path: Path) -> None:
    ca = tmp_path / "ca.pem"
    cert = tmp_path / "client.pem"
    key = tmp_path / "client.key"
    for f in (ca, cert, key):
        f.write_text("x")
    u = parse_broker_url(f"mqtts://host?ca={ca}&cert={cert}&key={key}&insecure=true")
    assert (u.ca_file, u.cert_file, u.key_file, u.insecure) == (str(ca), str(cert), str(key), True)
    u2 = parse_broker_url("mqtts://host", ca_file=ca, insecure=False)
    assert u2.ca_file == str(ca) and not u2.insecure and u2.scheme == "mqtts"
    with pytest.raises(ConfigError, match="TLS options need an mqtts"):
        parse_broker_url("mqtt://host", ca_file=ca)
    with pytest.raises(ConfigError, match="client key needs a client certificate"):
        parse_broker_url("mqtts://host", key_file=key)


def test_broker_url_value() -> None:
    u = BrokerUrl()
    assert str(u) == "mqtt://localhost:1883" and u.address == "localhost:1883"
    assert str(parse_broker_url("mqtt://[::1]:1884")) == "mqtt://[::1]:1884"


# --------------------------------------------------------------------------- secrets in errors
ISSUE_EXAMPLES = [  # issue 11: each printed (part of) the password
    "mqtt://robot:pa/SECRET@host:1883",
    "mqtt://robot:SECRET?zz@host:1883",
    "mqtt://robot:SECRET#zz@host:1883",
    "mqtt://robot:SE/CRET@host/x",
    "mqtt://robot:SECRET@host:SECRET",
    "mqtt://robot:SECRET@host:1883/path",
    "mqtt://robot:SECRET",  # the '@host' forgotten: the password parses as a port
    "mqtt://robot:SECRET@[::1",
    "mqtt://robot:[SECRET@host:1883",
    "mqtts://robot:SECRET@host?colour=blue",
    "mqtts://robot:SECRET@host?insecure=maybe",
    "mqtt://robot:SECRET@host?ca=x.pem",
    "http://robot:SECRET@host",
    "robot:SECRET@host:1883",
]


@pytest.mark.parametrize("url", ISSUE_EXAMPLES)
def test_malformed_urls_never_show_the_user_info(url: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_broker_url(url)
    message = str(err.value)
    assert "SECRET" not in message and "CRET" not in message, message
    if "@" in url:  # the user name is user info too (without an '@' it is the host)
        assert "robot" not in message, message
    assert "\n" not in message


# Passwords whose every 3-character window holds a Greek letter: no error text contains one, so
# any such window found in an error was echoed from the URL. The special characters are those
# that confuse URL parsers.
_GREEK = "αβγδεζηθικλμνξοπρστυφχψω"
_SPECIAL = ":/?#@[]% !&=+;,'\"\\"
_token = st.tuples(st.sampled_from(_GREEK), st.text(alphabet=_SPECIAL + string.ascii_letters, max_size=2))
_passwords = st.lists(_token, min_size=1, max_size=12).map(lambda ts: "".join(a + b for a, b in ts))
_TEMPLATES = [
    "mqtt://robot:{}@host:1883",
    "mqtt://robot:{}@host",
    "mqtts://robot:{}@host:8883",
    "mqtt://robot:{}@host:abc",
    "mqtt://robot:{}@host:99999",
    "mqtt://robot:{}@host/x",
    "mqtt://robot:{}@host:1883?zz=1",
    "mqtt://{}@host:1883",
    "mqtt://robot:{}",
    "mqtt://robot:{}@",
    "mqtt://robot:{}@[::1",
    "tcp://robot:{}@host",
]


def _windows(secret: str) -> list[str]:
    return [secret[i : i + 3] for i in range(len(secret) - 2)]


@settings(max_examples=300, deadline=None)
@given(password=_passwords, template=st.sampled_from(_TEMPLATES), encode=st.booleans())
@example(password="ααα@ααα", template="mqtt://robot:{}", encode=False)  # host text == password text
def test_no_part_of_the_password_is_ever_shown(password: str, template: str, encode: bool) -> None:
    url = template.format(quote(password, safe="") if encode else password)
    try:
        u = parse_broker_url(url)
    except ConfigError as exc:  # an error shows nothing of the user info
        shown = str(exc)
        leaked = [w for w in _windows(password) if w in shown]
    else:  # accepted: str() and repr() mask the password (the user name is shown)
        shown = str(u) + repr(u)
        # what is shown apart from the parts it must show (a host or user name may happen to share
        # text with the password: 'mqtt://robot:ααα@ααα' has the password 'ααα' and the host 'ααα')
        rest = shown.replace(u.host, "").replace(u.username or "", "")
        leaked = [w for w in _windows(u.password or "") if w in rest]
    assert not leaked, (url, shown)


# --------------------------------------------------------------------------- passwords not in argv
def test_password_from_elsewhere(tmp_path: Path) -> None:
    u = parse_broker_url("mqtt://robot@host", password="s3cret")
    assert (u.username, u.password) == ("robot", "s3cret") and "s3cret" not in str(u)
    with pytest.raises(ConfigError, match="give it once") as err:
        parse_broker_url("mqtt://robot:Xyzzy@host", password="s3cret")
    assert "Xyzzy" not in str(err.value) and "s3cret" not in str(err.value)
    with pytest.raises(ConfigError, match="needs a user name"):
        parse_broker_url("mqtt://host", password="s3cret")
    assert with_options(parse_broker_url("mqtt://robot@host"), password="pw").password == "pw"
    f = tmp_path / "pw"
    f.write_text("Hunter-42\nignored\n")
    assert read_password_file(f) == "Hunter-42"
    f.write_text("\n")
    with pytest.raises(ConfigError, match="first line is empty"):
        read_password_file(f)
    f.write_bytes(b"\xff\xfeHunter")
    with pytest.raises(ConfigError, match="not UTF-8") as err:
        read_password_file(f)
    assert "Hunter" not in str(err.value)
    with pytest.raises(ConfigError, match="password file"):
        read_password_file(tmp_path / "missing")

"""NAOqi robot URLs: forms, defaults, password sources; the password never appears in any message."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from framework.robots.naoqi.errors import PasswordMissing, RobotUrlError
from framework.robots.naoqi.url import PASSWORD_ENV, Secret, parse_robot_url

SECRET = "Zq8-SECRET-pw"


def test_naoqi_29_defaults_tcps_9503_and_login() -> None:
    u = parse_robot_url(f"naoqi://nao:{SECRET}@192.168.1.10", environ={})
    assert (u.protocol, u.port, u.login, u.user) == ("tcps", 9503, True, "nao")
    assert u.qi_url == "tcps://192.168.1.10:9503"
    assert u.password is not None and u.password.reveal() == SECRET
    assert SECRET not in str(u) and SECRET not in repr(u) and "***" in str(u)


def test_naoqi_25_defaults_tcp_9559_no_login() -> None:
    u = parse_robot_url("naoqi+tcp://10.0.0.5", environ={PASSWORD_ENV: SECRET})
    assert (u.protocol, u.port, u.login, u.user, u.password) == ("tcp", 9559, False, None, None)
    assert parse_robot_url("naoqi+tcp://127.0.0.1:37001").qi_url == "tcp://127.0.0.1:37001"


def test_password_may_contain_url_characters() -> None:
    assert parse_robot_url(f"naoqi://nao:pa/{SECRET}@host", environ={}).password == Secret(f"pa/{SECRET}")
    u = parse_robot_url(f"naoqi://nao:{SECRET}?zz@host:9503", environ={})
    assert u.password == Secret(f"{SECRET}?zz") and u.port == 9503
    assert parse_robot_url("naoqi://nao:a%40b@[::1]", environ={}).password == Secret("a@b")


def test_password_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(PASSWORD_ENV, SECRET)
    u = parse_robot_url("naoqi://192.168.1.10")
    assert u.user == "nao" and u.password == Secret(SECRET)


def test_password_from_file_one_or_two_lines(tmp_path: Path) -> None:
    f = tmp_path / "pw"
    f.write_text(SECRET + "\n")
    f.chmod(0o600)
    assert parse_robot_url(f"naoqi://h?password_file={f}", environ={}).password == Secret(SECRET)
    f.write_text("nao\n" + SECRET + "\n")
    u = parse_robot_url("naoqi://h", password_file=f, environ={PASSWORD_ENV: "other"})
    assert (u.user, u.password) == ("nao", Secret(SECRET))


def test_password_file_problems_name_the_file_not_the_content(tmp_path: Path) -> None:
    f = tmp_path / "pw"
    f.write_text(SECRET)
    f.chmod(0o644)
    with pytest.raises(RobotUrlError) as e:
        parse_robot_url("naoqi://h", password_file=f, environ={})
    assert "chmod 600" in str(e.value) and SECRET not in str(e.value)
    with pytest.raises(RobotUrlError, match="does not exist"):
        parse_robot_url("naoqi://h", password_file=tmp_path / "none", environ={})


def test_no_password_anywhere_is_a_clear_error() -> None:
    with pytest.raises(PasswordMissing, match=PASSWORD_ENV) as e:
        parse_robot_url("naoqi://h", environ={})
    assert "--" not in str(e.value)  # a library message names no CLI flag; the CLI adds it


@pytest.mark.parametrize(
    "url",
    [
        f"naoqi://nao:{SECRET}@host:99999",
        f"naoqi://nao:{SECRET}@host:0",
        f"naoqi://nao:{SECRET}@host:port",
        f"naoqi://nao:{SECRET}@host:",
        f"naoqi://nao:{SECRET}",
        f"naoqi://nao:{SECRET}@",
        f"naoqi://nao:{SECRET}@ho st",
        f"naoqi://nao:{SECRET}@host/path",
        f"naoqi://nao:{SECRET}@[::1",
        f"naoqis://nao:{SECRET}@host",
        f"{SECRET}://nao:{SECRET}@host",
        f"naoqi+tcp://nao:{SECRET}@host",
        f"naoqi://n@o:{SECRET}@host:99",
        f"naoqi://nao:{SECRET}@host?unknown=1",
        f"nao:{SECRET}@host",
        f"naoqi://nao:{SECRET}@host:{SECRET}",
    ],
)
def test_malformed_urls_never_show_the_password(url: str) -> None:
    with pytest.raises(RobotUrlError) as e:
        parse_robot_url(url, environ={})
    text = str(e.value)
    assert SECRET not in text and "Zq8" not in text
    assert e.value.__cause__ is None and (e.value.__context__ is None or e.value.__suppress_context__)
    assert text.startswith(("bad robot URL", "no password", "robot password")) and "\n" not in text


def test_secret_hides_itself() -> None:
    s = Secret(SECRET)
    assert SECRET not in repr(s) and SECRET not in str(s) and SECRET not in f"{s}"
    assert os.environ.get(PASSWORD_ENV) != SECRET

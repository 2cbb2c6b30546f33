"""Argument helpers shared by the sub-commands."""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from framework.core.errors import ConfigError
from framework.mqtt.broker_url import BrokerUrl, parse_broker_url, read_password_file, with_options

#: What --trust-model means (the help of every command that loads a model file).
TRUST_HELP = (
    "load a pickled model file (old format, or a plugin model that is not plain data); "
    "this file can run arbitrary code: only for files you made"
)


def warn_if_pickle(path: Path) -> None:
    """Say on stderr that the model file just written at ``path`` loads only with --trust-model
    when its model had to be saved as a pickle (a plug-in model whose state is not plain data)."""
    from framework.learning.user_models.files import read_header  # joblib: 'hri --help' stays fast

    if read_header(path)["payload_format"] == "joblib":
        print(
            f"warning: {path} is a pickle (the model's state is not plain data); it loads only "
            "with --trust-model",
            file=sys.stderr,
        )


def parse_key_values(items: Iterable[str], flag: str) -> dict[str, Any]:
    """``NAME=VALUE`` pairs given with ``flag`` (repeatable) as a dict.

    VALUE is parsed as JSON when it can be (numbers, ``true``, lists, objects), else taken as
    text; NAME must be an identifier. A malformed item is a one-line :class:`ConfigError`.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ConfigError(f"{flag} {item!r}: expected NAME=VALUE with NAME an identifier")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def name_flags(text: str, flags: Mapping[str, str]) -> str:
    """A library message with the command-line flag named where it names an option the command
    sets by that flag (``flags``: option name -> flag): ``option 'horizon'`` and `` horizon ``
    become ``--horizon``."""
    for name, flag in flags.items():
        text = text.replace(f"option {name!r}", flag).replace(f" {name} ", f" {flag} ")
    return text


@contextmanager
def errors_naming_flags(flags: Mapping[str, str]) -> Iterator[None]:
    """A :class:`ConfigError` raised inside names ``flags`` instead of the options they set
    (:func:`name_flags`)."""
    try:
        yield
    except ConfigError as exc:
        text = name_flags(str(exc), flags)
        if text == str(exc):
            raise
        raise ConfigError(text) from None


#: The environment variable a broker password may come from (instead of the command line).
PASSWORD_ENV = "HRI_BROKER_PASSWORD"
PASSWORD_HELP = (
    f"read the broker password from the first line of FILE (else ${PASSWORD_ENV} is used when "
    "the URL has a user name but no password; a password in the URL is visible in 'ps')"
)


def add_password_file_option(parser: Any) -> None:
    parser.add_argument("--password-file", type=str, default=None, metavar="FILE", help=PASSWORD_HELP)


def broker_from_args(url: str, password_file: str | None, env: Mapping[str, str] | None = None) -> BrokerUrl:
    """The :class:`~framework.mqtt.broker_url.BrokerUrl` of ``--broker URL``, its password from
    ``--password-file`` or ``$HRI_BROKER_PASSWORD`` when the URL has none."""
    u = parse_broker_url(url)
    if password_file is not None:
        try:
            return with_options(u, password=read_password_file(password_file))
        except ConfigError as exc:
            raise ConfigError(f"--password-file: {exc}") from None
    secret = (os.environ if env is None else env).get(PASSWORD_ENV)
    if secret and u.password is None and u.username is not None:
        return with_options(u, password=secret)
    return u


def plain_help(doc: str | None) -> str:
    """A module docstring as argparse help text: reStructuredText markup removed (````code````
    becomes ``code``, ``:class:`~a.b.C``` becomes ``C``, ``:func:`a.b``` becomes ``a.b``)."""

    def role(m: re.Match[str]) -> str:
        target = m.group(2)
        return target.rsplit(".", 1)[-1] if m.group(1) else target

    return re.sub(r":[a-z]+:`(~?)([^`]+)`", role, doc or "").replace("``", "")

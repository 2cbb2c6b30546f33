"""The NAOqi backend's errors: one class per thing a lab can get wrong or that can go wrong.

All are :class:`~framework.core.errors.HriError` subclasses, so the CLI prints them on one line
without a traceback and exits with the class's ``exit_code`` (listed in ``docs/pepper.md``). No
message ever contains the robot's password: messages that quote libqi are passed through
:func:`scrub` first, and URL errors are built without echoing the user's input (see
:mod:`framework.robots.naoqi.url`).
"""

from __future__ import annotations

import re
from urllib.parse import quote

from framework.core.errors import HriError


class NaoqiError(HriError):
    """Base of every error raised by the NAOqi backend."""

    exit_code = 3


class RobotUrlError(NaoqiError):
    """A robot URL (or its password source) that cannot be used (bad input, like a
    :class:`~framework.core.errors.ConfigError`, and passed through unchanged by the registry)."""

    exit_code = 2


class PasswordMissing(RobotUrlError):
    """A NAOqi 2.9 URL and no password anywhere (URL, password file, environment)."""


class QiUnavailable(NaoqiError):
    """The ``qi`` package (LibQi Python bindings) cannot be imported on this machine."""

    exit_code = 2


class RobotUnreachable(NaoqiError):
    """Nothing answers at the robot's address (refused, timed out, no route)."""

    exit_code = 3


class LoginRefused(NaoqiError):
    """The robot answered but refused the login (NAOqi 2.9, user ``nao``)."""

    exit_code = 4


class ServiceMissing(NaoqiError):
    """The robot lacks one or more NAOqi services the backend needs; ``services`` names them."""

    exit_code = 5

    def __init__(self, message: str, services: tuple[str, ...]) -> None:
        super().__init__(message)
        self.services = services


class RobotDisconnected(NaoqiError):
    """The connection to the robot was lost while the run was going on."""

    exit_code = 6


class CallTimeout(NaoqiError):
    """A NAOqi call did not answer within its time bound."""

    exit_code = 7

    def __init__(self, message: str, service: str, method: str, timeout_s: float) -> None:
        super().__init__(message)
        self.service = service
        self.method = method
        self.timeout_s = timeout_s


class RobotCallError(NaoqiError):
    """A NAOqi call failed on the robot (bad arguments, method missing, remote exception)."""

    exit_code = 8


def scrub(text: str, *secrets: str | None) -> str:
    """``text`` with every occurrence of each non-empty secret replaced by ``***``.

    Also removes the secret's percent-encoded forms (as they would appear in a URL). Used on
    every message that quotes something outside this package (libqi errors), as a second line
    of defence: the backend never passes the password into libqi messages in the first place.
    """
    out = text
    for secret in secrets:
        if not secret:
            continue
        for form in sorted({secret, quote(secret, safe=""), quote(secret)}, key=len, reverse=True):
            out = out.replace(form, "***")
    return out


_BOOST_WHERE = re.compile(r"\s*\[system:\d+ at [^\]]*\]")


def one_line(text: str, limit: int = 300) -> str:
    """A libqi message on one line: without the remote side's traceback (``\n\nAt:\n  file(line):
    function``), boost's source locations (``[system:98 at .../reactive_socket_service.hpp:161 ...]``)
    and line breaks, at most ``limit`` characters."""
    head = _BOOST_WHERE.sub("", text.split("\n\nAt:", 1)[0])
    out = " ".join(head.split())
    return out if len(out) <= limit else out[: limit - 3] + "..."

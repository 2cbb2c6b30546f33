"""How the operator console serves and what the operator may do (no web imports here).

:class:`ConsoleConfig` is what ``hri run --console`` and ``hri console LOG`` build;
:func:`parse_bind` reads ``[HOST:]PORT``; :func:`require_web_stack` tells clearly what to
install when the ``console`` extra is missing (the console runs on starlette and uvicorn, which
a robot-side installation does not need).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from pathlib import Path

from framework.core.errors import ConfigError
from framework.runtime.operator import AUTONOMY_LEVELS, AutonomyLevel

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: The packages of the ``console`` extra (``pip install 'adaptive-hri[console]'``).
WEB_STACK: tuple[str, ...] = ("starlette", "uvicorn", "websockets")


class ConsoleError(ConfigError):
    """The console cannot start (a busy port, an address it cannot bind, a missing package)."""


def require_web_stack() -> None:
    """Raise :class:`ConsoleError` naming what to install if the console's packages are missing."""
    missing = [name for name in WEB_STACK if importlib.util.find_spec(name) is None]
    if missing:
        raise ConsoleError(
            f"the operator console needs {', '.join(missing)}, which are not installed; "
            "install them with: pip install 'adaptive-hri[console]'"
        )


def parse_bind(value: str) -> tuple[str, int]:
    """``PORT``, ``HOST:PORT`` or ``[V6]:PORT`` -> ``(host, port)``; the host defaults to loopback.
    Raises :class:`ConfigError` naming what is wrong."""
    v = value.strip()
    host, port = DEFAULT_HOST, v
    if v.startswith("["):
        end = v.find("]")
        if end < 0 or v[end + 1 : end + 2] != ":":
            raise ConfigError(f"console address {value!r}: expected [IPV6]:PORT, e.g. [::1]:{DEFAULT_PORT}")
        host, port = v[1:end], v[end + 2 :]
    elif ":" in v:
        host, port = v.rsplit(":", 1)
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(
            f"console address {value!r}: expected a port number 0..65535 "
            f"([HOST:]PORT, e.g. {DEFAULT_HOST}:{DEFAULT_PORT})"
        )
    if not host:
        raise ConfigError(f"console address {value!r}: the host is empty")
    return host, int(port)


@dataclass(frozen=True)
class StateLimits:
    """Bounds of the state model (and so of a snapshot)."""

    transcript_lines: int = 500
    decisions: int = 200
    rewards_per_talk: int = 2000
    talks: int = 200
    recent_steps: int = 30
    adaptations: int = 100
    operator_commands: int = 100
    text_chars: int = 600


#: The confirm deadline (wall seconds) an operator may set, on the command line and on the page.
MIN_DEADLINE_S = 1.0
MAX_DEADLINE_S = 600.0


def deadline_problem(what: str, value: float) -> str | None:
    """Why ``value`` is not a confirm deadline (one wording everywhere), or None."""
    if MIN_DEADLINE_S <= value <= MAX_DEADLINE_S:
        return None
    return f"{what} must be between {MIN_DEADLINE_S:g} and {MAX_DEADLINE_S:g} seconds (got {value:g})"


@dataclass(frozen=True)
class ConsoleConfig:
    """How the console serves and what the operator may do."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    #: The access token: given here, else the first line of ``token_file``, else
    #: ``$HRI_CONSOLE_TOKEN``, else (only off loopback) a new one printed once. A token that is
    #: given is required on loopback too.
    token: str | None = None
    token_file: Path | None = None
    #: True: require a token on loopback as well (a new one if none is given).
    require_token: bool | None = None
    #: More names the Host header may carry (e.g. the machine's name when bound to its address).
    extra_hosts: tuple[str, ...] = ()
    #: Autonomy at start, and how long ``confirm`` waits for the operator (wall seconds).
    autonomy: AutonomyLevel = "auto"
    confirm_deadline_s: float = 10.0
    #: How long ``manual`` waits for a choice (None: until the operator chooses).
    manual_timeout_s: float | None = None
    #: The run starts its first talk only once a browser shows the console (has drawn its state).
    wait_for_viewer: bool = False
    #: False: a watch-only console (review() returns at once, control commands are refused).
    interactive: bool = True
    #: The run uses the virtual clock: watch-only, snapshots instead of frames, no network
    #: timeouts on loop time (see :mod:`framework.runtime.console.server`).
    virtual_clock: bool = False
    title: str = "adaptive-hri console"
    #: permessage-deflate on the WebSocket; None: only off loopback.
    compress: bool | None = None
    client_queue: int = 512
    max_clients: int = 32
    send_timeout_s: float = 15.0
    #: Operator messages: size (also the WebSocket frame limit) and rate per browser.
    max_message_bytes: int = 16 * 1024
    commands_per_s: float = 20.0
    command_burst: int = 40
    #: say/action/stop waiting for the planner at most.
    intervention_queue: int = 64
    state_limits: StateLimits = field(default_factory=StateLimits)

    def __post_init__(self) -> None:
        if self.autonomy not in AUTONOMY_LEVELS:
            raise ConfigError(
                f"console autonomy {self.autonomy!r} is not one of {', '.join(AUTONOMY_LEVELS)}"
            )
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"console port {self.port} is not in 0..65535")
        problem = deadline_problem("the console's confirm deadline", self.confirm_deadline_s)
        if problem:
            raise ConfigError(problem)
        if self.manual_timeout_s is not None and not 0 < self.manual_timeout_s < math.inf:
            raise ConfigError(
                f"the console's manual timeout must be positive (got {self.manual_timeout_s:g})"
            )

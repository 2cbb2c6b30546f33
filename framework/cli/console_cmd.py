"""``hri console LOG``: review a recorded run in the operator console, with a time slider.

The page is the one ``hri run --console`` serves (docs/console.md), showing the run as it was at
the time chosen with the slider (play, previous/next decision); nothing can be controlled. The
script tree comes from ``--script``, else from the script the log names if it is at hand, else
from the steps the log contains. Serves until Ctrl-C.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.core.errors import ConfigError, HriError
from framework.core.signals import on_stop_signal
from framework.runtime.console.config import ConsoleConfig, parse_bind, require_web_stack
from framework.runtime.console.script_tree import script_tree

if TYPE_CHECKING:
    from framework.runtime.console.replay import ReplayLog
    from framework.runtime.console.server import ConsoleServer

CONSOLE_DEFAULT = "127.0.0.1:8765"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "console",
        help="review a recorded run in the browser (time slider)",
        description="Serve the operator console for a JSON Lines event log written by hri run --log: the "
        "page shows the run at the time chosen with a slider. Serves until Ctrl-C.",
    )
    p.add_argument("log", type=Path, metavar="LOG", help="event log written by hri run --log")
    p.add_argument(
        "--script",
        type=Path,
        default=None,
        metavar="FILE",
        help="the run's activity script, shown as a tree (default: the one the log names, if it exists)",
    )
    p.add_argument(
        "--bind",
        default=CONSOLE_DEFAULT,
        metavar="[HOST:]PORT",
        help=f"where to serve (default {CONSOLE_DEFAULT}); off loopback a token is required",
    )
    p.add_argument(
        "--token-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="the access token (first line of FILE; else $HRI_CONSOLE_TOKEN; else a new one is "
        "printed once when binding off loopback)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    require_web_stack()
    try:
        host, port = parse_bind(args.bind)
    except ConfigError as exc:
        raise ConfigError(f"--bind: {exc}") from None
    from framework.runtime.console.replay import ReplayLog  # keeps `hri --help` fast: numpy, rich

    # optional: the console's web stack (uvicorn, starlette)
    from framework.runtime.console.server import ConsoleServer

    log = ReplayLog.load(args.log)  # EventLogError names FILE:LINE of every broken line
    cfg = ConsoleConfig(
        host=host,
        port=port,
        token_file=args.token_file,
        interactive=False,
        title=f"replay of {args.log.name}",
    )
    console = ConsoleServer(cfg, replay=log, tree=_tree(log, args.script))
    asyncio.run(_serve(console))
    return 0


def _tree(log: ReplayLog, script: Path | None) -> dict[str, Any]:
    """The script tree: ``script``, else the log's script if it is at hand, else the log's steps."""
    path = script if script is not None else (Path(log.script_file()) if log.script_file() else None)
    if path is None:
        return dict(log.flat_tree())
    if not path.is_file():
        if script is not None:
            print(f"warning: {path}: no such file; showing the steps of the log", file=sys.stderr)
        return dict(log.flat_tree())
    from framework.dsl.loader import load_script  # keeps `hri --help` fast: jsonschema, yaml

    try:
        return script_tree(load_script(path))
    except HriError as exc:  # a script that no longer validates still replays
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(
            f"warning: {path}: cannot load the script ({first}); showing the steps of the log",
            file=sys.stderr,
        )
        return dict(log.flat_tree())


async def _serve(console: ConsoleServer) -> None:
    """Serve until Ctrl-C / SIGTERM (every one of them: the console stops quickly)."""
    # optional: the console's web stack (uvicorn, starlette)
    from framework.runtime.console.server import console_banner

    stop = asyncio.Event()
    with on_stop_signal(asyncio.get_running_loop(), lambda signum: stop.set(), once=False):
        await console.start()
        print(console_banner(console), file=sys.stderr, flush=True)
        print("serving until Ctrl-C", file=sys.stderr, flush=True)
        try:
            await stop.wait()
        finally:
            await console.stop()

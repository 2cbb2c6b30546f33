"""``hri replay LOG``: print the transcript of a recorded session again.

The log is validated first (a broken line is reported as ``FILE:LINE: message``); the same
renderer as the live ``hri run`` transcript is used, so the output matches what was shown live.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from framework.cli.console import make_console
from framework.runtime.event_log import read_log


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "replay",
        help="print the transcript of a recorded event log",
        description="Print the transcript of a JSON Lines event log written by 'hri run --log FILE'.",
    )
    p.add_argument("log", type=Path, metavar="LOG", help="event log (JSON Lines)")
    p.add_argument(
        "--top",
        type=int,
        default=3,
        metavar="K",
        help="candidates shown per decision, and shares per round (default 3; 0 = all)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from framework.runtime.transcript import Transcript  # heavy: rich

    messages = read_log(args.log)
    transcript = Transcript(make_console(), top=max(0, args.top))
    transcript.render(messages)
    transcript.print_summary()
    return 0

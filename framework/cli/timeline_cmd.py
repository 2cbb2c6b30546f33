"""``hri timeline LOG --out FILE.png``: draw a recorded session with matplotlib (PNG, JPEG, SVG, PDF, ...)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from framework.runtime.event_log import read_log
from framework.runtime.timeline import draw_timeline, image_format


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "timeline",
        help="draw a recorded event log as a timeline image",
        description="Draw robot actions and expressive state, user speech, and the "
        "emotion and gaze shares per round of an event log, in the image "
        "format the file suffix names (.png, .jpg, .svg, .pdf, ...).",
    )
    p.add_argument("log", type=Path, metavar="LOG", help="event log (JSON Lines) from 'hri run --log'")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="FILE",
        help="image to write (.png, .jpg, .svg, .pdf, ...; its directory must exist)",
    )
    p.add_argument("--talk", type=int, default=None, metavar="N", help="draw only talk N (1-based)")
    p.add_argument("--title", default=None, help="figure title (default: the log's file name)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    image_format(args.out)  # a suffix it cannot write or a missing directory: before any work
    messages = read_log(args.log)
    out = draw_timeline(
        messages,
        args.out,
        title=args.title or args.log.name,
        talk=None if args.talk is None else args.talk - 1,
    )
    print(f"wrote {out}")
    return 0

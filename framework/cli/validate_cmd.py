"""``hri validate FILE...``: check activity scripts before running them.

Prints every problem as ``FILE:LINE:COL: message`` (one per line, sorted), or ``FILE: ok``;
exits 1 if any file has a problem. ``--tree`` also prints each valid script as a tree.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from framework.cli.options import plain_help
from framework.core.errors import HriError, Problem
from framework.core.registry import load_module


def _cmd(args: argparse.Namespace) -> int:
    from framework.dsl.loader import load_script, validate_file  # heavy: jsonschema; only when validating

    for spec in args.actions or []:
        load_module(spec)
    failed = False
    for f in args.files:
        try:
            problems = validate_file(f)
        except HriError:  # a plug-in that cannot be loaded: the user's error, not the script's
            raise
        except RecursionError:
            problems = [Problem(f, 1, 1, "script is nested too deeply to validate")]
        except Exception as exc:  # noqa: BLE001 - never a traceback from validate
            problems = [Problem(f, 1, 1, f"internal error while validating: {type(exc).__name__}: {exc}")]
        for p in problems:
            print(p)
        if problems:
            failed = True
        else:
            print(f"{f}: ok")
            if args.tree:
                print(load_script(f).describe())
    sys.stdout.flush()
    return 1 if failed else 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "validate",
        help="check activity scripts (syntax, actions, events, variables)",
        description=plain_help(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="activity script(s) to check")
    p.add_argument(
        "--actions",
        action="append",
        metavar="MODULE",
        help="import a module or .py file that registers custom actions (repeatable)",
    )
    p.add_argument("--tree", action="store_true", help="print each valid script as a tree")
    p.set_defaults(func=_cmd)

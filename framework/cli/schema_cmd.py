"""``hri schema``: print the JSON Schema of activity scripts (for editor autocompletion).

The schema is generated from the loader's own grammar (framework.dsl.grammar), with the
actions registered right now (built-ins, entry-point plug-ins and --actions modules) and each
action's parameter schema for do steps, and the DSL event names.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from framework.cli.options import plain_help
from framework.core.errors import ConfigError
from framework.core.registry import load_module


def _cmd(args: argparse.Namespace) -> int:
    from framework.dsl.json_schema import build_schema  # keeps `hri --help` fast: yaml

    for spec in args.actions or []:
        load_module(spec)
    text = json.dumps(build_schema(), indent=2) + "\n"
    if args.out:
        try:
            Path(args.out).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"cannot write {args.out}: {exc.strerror}") from None
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of activity scripts (editor autocompletion)",
        description=plain_help(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--actions",
        action="append",
        metavar="MODULE",
        help="import a module or .py file that registers custom actions (repeatable)",
    )
    p.add_argument("-o", "--out", metavar="FILE", help="write the schema to FILE instead of stdout")
    p.set_defaults(func=_cmd)

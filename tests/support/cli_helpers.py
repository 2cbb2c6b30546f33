"""Run the DSL's ``hri`` sub-commands (validate, schema) in-process without importing every
other sub-command module (which ``framework.cli.main.build_parser`` does)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from framework.cli import schema_cmd, validate_cmd
from framework.core.errors import HriError


def hri(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="hri")
    sub = parser.add_subparsers(dest="command")
    validate_cmd.register(sub)
    schema_cmd.register(sub)
    args = parser.parse_args(list(argv))
    try:
        return int(args.func(args))
    except HriError as exc:
        print(f"error: {exc}")
        return exc.exit_code

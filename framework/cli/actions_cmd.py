"""``hri actions``: list every registered action with its description and parameters.

Built-ins, actions of installed plugins (entry point group ``adaptive_hri.actions``) and those
of ``--actions MODULE`` are listed; ``--json`` prints machine-readable output (the parameter
JSON Schemas included) for editors and tools.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from framework.cli.console import make_console


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "actions",
        help="list the registered actions and their parameters",
        description="List every registered action (built-in, installed plugins, "
        "--actions modules) with its description and parameters.",
    )
    p.add_argument("--json", action="store_true", help="print JSON (name, description, adaptive, parameters)")
    p.add_argument(
        "--actions",
        action="append",
        default=[],
        metavar="MODULE",
        help="also import custom actions from a module or .py file (repeatable)",
    )
    p.set_defaults(func=run)


def describe_parameters(schema: dict[str, Any]) -> str:
    """A one-line human summary of an action's parameter schema."""
    props: dict[str, Any] = schema.get("properties", {})
    required = set(schema.get("required", []))
    if not props:
        return "-"
    parts = []
    for name, spec in props.items():
        if "enum" in spec:
            kind = "|".join(str(v) for v in spec["enum"])
        else:
            t = spec.get("type", "any")
            kind = "|".join(t) if isinstance(t, list) else str(t)
        lo, hi = spec.get("minimum"), spec.get("maximum")
        extra = (
            f" {lo}..{hi}"
            if lo is not None and hi is not None
            else f" >= {lo}"
            if lo is not None
            else f" <= {hi}"
            if hi is not None
            else ""
        )
        parts.append(f"{name}: {kind}{extra}{' (required)' if name in required else ''}")
    return "; ".join(parts)


def action_records() -> list[dict[str, Any]]:
    from actions import ACTIONS  # registers every built-in action: only to list them

    return [
        {
            "name": name,
            "description": cls.description,
            "adaptive": bool(cls.adaptive),
            "module": cls.__module__,
            "parameters": cls.parameters,
        }
        for name, cls in ACTIONS.items()
    ]


def run(args: argparse.Namespace) -> int:
    from framework.app.session import load_action_modules  # keeps `hri --help` fast (jsonschema, rich)

    load_action_modules(list(args.actions))
    records = action_records()
    if args.json:
        print(json.dumps(records, indent=2, sort_keys=True))
        return 0
    from rich.table import Table  # heavy: rich (not for --json)

    console = make_console()
    table = Table(show_edge=False, title=f"{len(records)} registered actions", title_justify="left")
    table.add_column("action", style="bold cyan", no_wrap=True)
    table.add_column("kind")
    table.add_column("parameters")
    table.add_column("description")
    for r in sorted(records, key=lambda r: (r["adaptive"], r["name"])):
        table.add_row(
            r["name"],
            "adaptive" if r["adaptive"] else "basic",
            describe_parameters(r["parameters"]),
            r["description"],
        )
    console.print(table)
    return 0

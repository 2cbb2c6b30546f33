"""``hri rules PERSONA``: list a persona's expert-system rules with priority and text."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from framework.cli.console import make_console
from framework.core.errors import ConfigError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "rules",
        help="list a persona's expert-system rules",
        description="List the rules of a persona's rule file (simulator/rules/PERSONA.rules) in "
        "evaluation order: priority, name, conditions and conclusion, line. The file is "
        "checked first; problems are reported as FILE:LINE:COL.",
    )
    p.add_argument("persona", metavar="PERSONA", help="persona name, or a .rules file")
    p.add_argument("--plain", action="store_true", help="one rule per line, no table")
    p.set_defaults(func=run)


def rule_file_for(persona: str) -> Path:
    from simulator.expert_system.engine import RULES_DIR, rules_path  # heavy: durable_rules

    if persona.endswith(".rules") or "/" in persona:
        return Path(persona)
    path = rules_path(persona)
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in RULES_DIR.glob("*.rules")))
        raise ConfigError(f"no rule file for persona {persona!r} (known: {known}; or give a .rules file)")
    return path


def run(args: argparse.Namespace) -> int:
    from simulator.expert_system.language import load_rules  # heavy: durable_rules

    path = rule_file_for(args.persona)
    rf = load_rules(path)
    ordered = sorted(rf.rules, key=lambda r: (r.priority, r.index))
    if args.plain:
        for r in ordered:
            print(f"{r.priority:>4}  {r.name}: {r.text()}  ({path.name}:{r.line})")
    else:
        from rich.table import Table  # heavy: rich (not for --plain)

        table = Table(title=f"{path} - {len(rf.rules)} rules, levels {', '.join(map(str, rf.levels))}")
        table.add_column("pri", justify="right")
        table.add_column("rule")
        table.add_column("when ... then", overflow="fold")
        table.add_column("line", justify="right")
        for r in ordered:
            table.add_row(str(r.priority), r.name, r.text(), str(r.line))
        make_console().print(table)
    return 0

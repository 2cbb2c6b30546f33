"""``hri explain``: which expert-system rules fired for one sample, and why the label came out.

Two ways to pick the sample::

    hri explain --persona talkative --seed 0 --sim 3 --round 5   # re-simulates simulation 3 of seed 0
    hri explain --persona talkative --sample-row data/base.csv:42  # a row of a dataset file
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from framework.cli.console import make_console
from framework.core.errors import ConfigError
from framework.interaction.features import split_sample
from framework.learning.dataset import read_dataset


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "explain",
        help="show which rules fired for one sample and why its label came out",
        description="Explain the expert system's label of one sample: either re-simulate simulation "
        "--sim of a dataset generated with --seed and take round --round (1..12), or read "
        "the row at LINE of a dataset CSV (--sample-row FILE:LINE, LINE as in an editor).",
    )
    p.add_argument(
        "--persona",
        default=None,
        metavar="NAME",
        help="persona (default: the row's meta_persona with --sample-row, else talkative)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the generated dataset (default 0)")
    p.add_argument("--sim", type=int, default=None, metavar="K", help="simulation id (meta_sim_id)")
    p.add_argument("--round", type=int, default=None, metavar="R", help="round 1..12 (meta_round)")
    p.add_argument(
        "--individual", type=int, default=None, metavar="SEED", help="individual (meta_individual)"
    )
    p.add_argument("--sample-row", default=None, metavar="CSV:LINE", help="a row of a dataset file")
    p.add_argument("--rules", type=Path, default=None, metavar="FILE", help="rule file to use instead")
    p.set_defaults(func=run)


def _fmt_shares(d: Any) -> str:
    items = sorted(((k, float(v)) for k, v in d.items() if float(v) > 0), key=lambda kv: -kv[1])
    return ", ".join(f"{k} {v:.2f}" for k, v in items) or "-"


def _row(spec: str) -> tuple[Any, str, str]:
    path_s, sep, line_s = spec.rpartition(":")
    if not sep or not line_s.isdigit():
        raise ConfigError(f"--sample-row {spec!r}: expected FILE:LINE (LINE >= 2; line 1 is the header)")
    line = int(line_s)
    ds = read_dataset(path_s)
    if not 2 <= line <= len(ds) + 1:
        raise ConfigError(f"{path_s}: line {line} is not a data row (rows are on lines 2..{len(ds) + 1})")
    return ds.X[line - 2], str(ds.y[line - 2]), str(ds.meta["persona"][line - 2])


def run(args: argparse.Namespace) -> int:
    from rich.markup import escape  # heavy: rich

    from simulator.batch.datasets import replay_simulation  # heavy: durable_rules
    from simulator.behaviour.persona import load_persona  # heavy: jsonschema
    from simulator.expert_system.engine import engine_for, persona_rules  # heavy: durable_rules

    console = make_console()
    row: tuple[Any, str, str] | None = None
    if args.sample_row is not None:
        if args.sim is not None or args.round is not None:
            raise ConfigError("give either --sample-row or --sim/--round, not both")
        row = _row(args.sample_row)
    persona_name = args.persona or (row[2] if row is not None and row[2] else "talkative")
    args.persona = persona_name
    persona = load_persona(persona_name)
    engine = engine_for(args.rules if args.rules is not None else persona_rules(persona))
    truth = None
    recorded: str | None = None
    if row is not None:
        vec, recorded, _ = row
        before, robot, action, after = split_sample(vec)
        console.print(f"[bold]{args.sample_row}[/bold] (persona {persona.name}, rules {engine.rules.file})")
    else:
        if args.sim is None or args.round is None:
            raise ConfigError("give --sim K and --round R (or --sample-row CSV:LINE)")
        if not 1 <= args.round <= 12:
            raise ConfigError("--round must be 1..12")
        if args.sim < 0:
            raise ConfigError("--sim must be >= 0")
        tr = replay_simulation(
            args.sim, persona=args.persona, seed=args.seed, individual=args.individual, rules=args.rules
        )
        s = tr.samples[args.round - 1]
        before, robot, action, after = s.before, s.robot_before, s.action, s.after
        truth = tr.truths[args.round]
        recorded = s.label
        who = persona.name if args.individual is None else f"{persona.name} individual {args.individual}"
        console.print(
            f"[bold]{who}, seed {args.seed}, simulation {args.sim}, round {args.round}[/bold] "
            f"(robot gaze strategy {tr.strategy})"
        )
        if args.individual is not None:
            console.print(f"  deviates from the persona: {', '.join(tr.user.profile.deviations) or '-'}")
    changed = robot.apply(action) != robot
    console.print(
        f"robot before: volume {robot.volume}, rate {robot.speech_rate}, pitch {robot.pitch}, "
        f"gesture {robot.gesture_style}, movements {'on' if robot.movements else 'off'}, "
        f"gaze {'on' if robot.gaze else 'off'}"
    )
    console.print(f"action: [bold]{action}[/bold]" + ("" if changed else " (changes nothing: at its bound)"))
    console.print(
        f"before: emotions {_fmt_shares(before.emotions)}; gaze {_fmt_shares(before.gaze)}; "
        f"speech {before.user_speech_time:.2f}, questions {before.number_of_question_asked}"
    )
    console.print(f"after:  emotions {_fmt_shares(after.emotions)}; gaze {_fmt_shares(after.gaze)}")
    if truth is not None:
        console.print(
            f"latent (hidden from the rules): quality {truth.quality:+.2f}, "
            f"mood {truth.mood:+.2f}, "
            f"comfort {truth.comfort:+.2f}"
        )
    j = engine.judge(before, robot, action, after)
    console.print("rules fired, in order:")
    for r in j.fired:
        tested = sorted({t.field for p in r.patterns if "sample" in p.kinds for t in p.tests})
        vals = ", ".join(
            f"{f}={j.facts[f]:.3f}" if isinstance(j.facts[f], float) else f"{f}={j.facts[f]}" for f in tested
        )
        mark = "*" if r is j.deciding else " "
        line = f" {mark}{r.priority:>3} {r.name:<28} {r.text()}" + (f"   [{vals}]" if vals else "")
        console.print(escape(line))
    assert j.deciding is not None
    console.print(
        f"label: [bold]{j.label}[/bold] - decided by rule {j.deciding.name} "
        f"({Path(j.deciding.file).name}:{j.deciding.line}), the first label rule of the first "
        f"level (priority {j.deciding.priority}) that reached one"
    )
    if recorded is not None and recorded != j.label:
        console.print(
            f"[yellow]note: the dataset recorded {recorded!r}; the rule file changed since, or "
            "the row's rounded values cross a threshold[/yellow]"
        )
    return 0

"""``hri generate``: the paper's Algorithm 2 - simulate talks and write a labelled dataset.

Example (the paper's 36,000-sample base dataset)::

    hri generate --sims 3000 --persona talkative --out data/base.csv --seed 0
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.cli.console import make_console
from framework.cli.options import parse_key_values
from framework.cli.reporting import RichReporter
from framework.core.errors import ConfigError
from framework.decision.module import DECISION_MODULES

if TYPE_CHECKING:
    from simulator.batch.datasets import ModulePolicyFactory


def shipped_personas() -> list[str]:
    """The personas in the simulator's persona folder (``simulator.behaviour.persona.PERSONA_DIR``),
    found without importing the simulator (225 ms: ``hri --help`` would pay it)."""
    spec = importlib.util.find_spec("simulator")
    if spec is None or not spec.submodule_search_locations:
        return []
    folder = Path(next(iter(spec.submodule_search_locations))) / "personas"
    return sorted(p.stem for p in folder.glob("*.yaml"))


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "generate",
        help="simulate talks and write a labelled dataset (Algorithm 2)",
        description="Run N simulated talks of 12 rounds with a simulated user of a persona (a random "
        "robot gaze strategy per talk, a random action policy by default) and write the "
        "samples (51 features, label, meta_* columns) as CSV. The same seed gives the same "
        "bytes whatever the number of workers; an interrupted run resumes when re-run with "
        "the same arguments.",
    )
    p.add_argument("--sims", type=int, required=True, metavar="N", help="simulations (12 samples each)")
    p.add_argument(
        "--persona",
        default="talkative",
        metavar="NAME",
        help=f"persona name ({', '.join(shipped_personas())}) or a persona .yaml file",
    )
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="CSV file to write")
    p.add_argument("--seed", type=int, default=0, help="seed of the whole run (default 0)")
    p.add_argument(
        "--workers", type=int, default=None, metavar="W", help="worker processes (default: all cores)"
    )
    p.add_argument(
        "--individual",
        type=int,
        default=None,
        metavar="SEED",
        help="simulate one individual sampled from the persona (preferences deviate)",
    )
    p.add_argument(
        "--policy",
        default="random",
        metavar="NAME",
        help="action policy: random (default) or a registered decision module (fixed, mpc, ...)",
    )
    p.add_argument(
        "--policy-option",
        action="append",
        default=[],
        metavar="K=V",
        help="option for the decision module (repeatable; V parsed as JSON)",
    )
    p.add_argument(
        "--rules",
        type=Path,
        default=None,
        metavar="FILE",
        help="rule file to use instead of the persona's (simulator/rules/<persona>.rules)",
    )
    p.add_argument("--fresh", action="store_true", help="discard an unfinished earlier run of --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # heavy: durable_rules
    from simulator.batch.datasets import ModulePolicyFactory, UnfinishedRunError, generate_dataset

    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers must be at least 1")
    policy: ModulePolicyFactory | None = None
    if args.policy != "random" or args.policy_option:
        DECISION_MODULES.get(args.policy)  # ConfigError naming the known modules
        from framework.app.session import default_model  # keeps `hri --help` fast (jsonschema, rich)

        policy = ModulePolicyFactory(
            args.policy,
            parse_key_values(args.policy_option, "--policy-option"),
            provided={"model": default_model},
        )
    console = make_console(stderr=True, highlight=True)
    t0 = time.perf_counter()
    stats: dict[str, Any] = {}
    try:
        ds = generate_dataset(
            args.sims,
            persona=args.persona,
            seed=args.seed,
            policy_factory=policy,
            workers=args.workers,
            out=args.out,
            reporter=RichReporter(console, enabled=not args.no_progress),
            individual=args.individual,
            rules=args.rules,
            fresh=args.fresh,
            stats=stats,
        )
    except UnfinishedRunError as exc:
        raise ConfigError(f"{exc} (--fresh)") from None
    dt = time.perf_counter() - t0
    resumed = int(stats.get("resumed_sims", 0))
    if resumed:
        console.print(f"resumed an interrupted run: {resumed} of {args.sims} simulations were already done")
    counts = ds.label_counts()
    shares = ", ".join(f"{k} {v / max(1, len(ds)):.1%}" for k, v in counts.items())
    new = len(ds) - 12 * resumed
    console.print(
        f"wrote {len(ds)} samples ({args.sims} simulations) to {args.out} in {dt:.1f} s "
        f"({new / max(dt, 1e-9):.0f} new samples/s); labels: {shares}"
    )
    return 0

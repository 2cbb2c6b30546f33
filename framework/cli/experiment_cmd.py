"""``hri experiment compare|evaluate|timing|adapt|horizon|rl --out DIR``: one experiment of the paper.

Each experiment writes its raw results (``raw.json``), tables (Markdown + CSV), figures (PNG) and
``section.json`` into ``DIR/<experiment>/``, reuses the cached base dataset, models and finished
units in ``DIR``, and rewrites ``DIR/report.md`` with every experiment present. Defaults are the
paper's protocol (SPEC section 9); ``--quick`` starts from the reduced counts of ``hri reproduce
--quick``. ``--render-only`` computes nothing: it writes the section again from its saved raw results.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.cli.console import make_console
from framework.cli.reporting import RichReporter
from framework.core.errors import ConfigError

if TYPE_CHECKING:
    from rich.console import Console

    from framework.experiments.common import Protocol

EXPERIMENT_HELP: dict[str, str] = {
    "compare": "Tables 2-5: every user model x outlier removal, held-out accuracy / F1, training time, size",
    "evaluate": "Fig. 5: reward per simulated experiment with the MPC module, per model, with "
    "significance tests",
    "timing": "Fig. 6: time of adaptive_decision per model over simulated interactions",
    "adapt": "Fig. 7: adaptation to simulated individuals over many talks (retrain, ensemble, none)",
    "horizon": "beyond the paper: MPC horizons 1, 2, 3 with the label and the level objective, per persona",
    "rl": "beyond the paper: RL learners (LinUCB, linear Q-learning) on the Gymnasium environment vs. MPC",
}


def _csv(kind: type, value: str) -> tuple[Any, ...]:
    try:
        items = tuple(kind(v.strip()) for v in value.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {value!r}") from None
    if not items:
        raise argparse.ArgumentTypeError("empty list")
    return items


def _names(value: str) -> tuple[str, ...]:
    return _csv(str, value)


def _ints(value: str) -> tuple[int, ...]:
    return _csv(int, value)


def add_common(p: argparse.ArgumentParser) -> None:
    """Options every experiment (and ``hri reproduce``) takes."""
    p.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="output folder (cache, figures, report)"
    )
    p.add_argument("--seed", type=int, default=None, help="seed of every random choice (default 0)")
    p.add_argument("--quick", action="store_true", help="the reduced counts of 'hri reproduce --quick'")
    p.add_argument(
        "--sims",
        type=int,
        default=None,
        metavar="N",
        help="simulated experiments in the base dataset (default 3000 = 36,000 samples)",
    )
    p.add_argument("--persona", default=None, metavar="P", help="simulated persona (default talkative)")
    p.add_argument(
        "--backend",
        choices=("loky", "threading", "dask"),
        default="loky",
        help="joblib backend for independent runs (default loky = processes)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler address (tcp://host:8786) for --backend dask; without it a local "
        "cluster is started",
    )
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel jobs (default: all cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--render-only",
        action="store_true",
        help="compute nothing: write the section(s) and the report again from the raw results saved in "
        "DIR/<experiment>/raw.json (protocol options, if given, must match those results)",
    )


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "experiment",
        help="run one of the paper's experiments",
        description="Run one experiment of the paper (SPEC section 9) into DIR and update "
        "DIR/report.md. Finished parts are cached in DIR and reused.",
    )
    sub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    sub.required = True
    for name, text in EXPERIMENT_HELP.items():
        sp = sub.add_parser(name, help=text, description=text)
        add_common(sp)
        if name in ("compare", "evaluate", "timing"):
            sp.add_argument(
                "--models",
                type=_names,
                default=None,
                metavar="M,M",
                help="user models (default dt,rf,adaboost,lgbm,knn,random,one_rule)",
            )
        if name == "compare":
            sp.add_argument(
                "--outliers",
                type=_names,
                default=None,
                metavar="O,O",
                help="outlier removal methods (default none,if,lof,ocsvm)",
            )
        if name in ("evaluate", "rl"):
            sp.add_argument(
                "--experiments",
                type=int,
                default=None,
                metavar="N",
                help="simulated experiments (talks of 12 rounds) per model (default 300)",
            )
        if name == "timing":
            sp.add_argument(
                "--interactions",
                type=int,
                default=None,
                metavar="N",
                help="timed decisions per model (default 3600)",
            )
        if name == "adapt":
            sp.add_argument(
                "--talks", type=int, default=None, metavar="N", help="talks per individual (default 50)"
            )
            sp.add_argument(
                "--repetitions",
                type=int,
                default=None,
                metavar="N",
                help="individuals (repetitions) (default 30)",
            )
            sp.add_argument(
                "--base-samples",
                type=int,
                default=None,
                metavar="N",
                help="bootstrapped base rows per retraining (weight 0.05)",
            )
            sp.add_argument(
                "--adapt-models",
                type=_names,
                default=None,
                metavar="M,M",
                help="models to adapt (default rf,lgbm)",
            )
        if name == "horizon":
            sp.add_argument(
                "--horizons", type=_ints, default=None, metavar="H,H", help="horizons (default 1,2,3)"
            )
            sp.add_argument(
                "--experiments",
                type=int,
                default=None,
                metavar="N",
                help="simulated people (talks) per persona and setting (default 300)",
            )
            sp.add_argument("--model", default=None, metavar="M", help="user model (default lgbm)")
            sp.add_argument(
                "--personas",
                type=_names,
                default=None,
                metavar="P,P",
                help="personas (default talkative,reserved,anxious,lively,steady,contrast)",
            )
            sp.add_argument(
                "--horizon-sims",
                type=int,
                default=None,
                metavar="N",
                help="simulated talks in each persona's base dataset (default 1000)",
            )
        if name == "rl":
            sp.add_argument(
                "--episodes",
                type=int,
                default=None,
                metavar="N",
                help="training episodes (talks) per learner (default 3000)",
            )
        sp.set_defaults(func=run)


def _options(args: argparse.Namespace) -> list[tuple[str, str]]:
    """(option's dest, Protocol field) of every protocol option of this command."""
    pairs = [
        ("seed", "seed"),
        ("sims", "sims"),
        ("persona", "persona"),
        ("models", "models"),
        ("outliers", "outliers"),
        ("interactions", "interactions"),
        ("talks", "talks"),
        ("repetitions", "repetitions"),
        ("base_samples", "base_samples"),
        ("adapt_models", "adapt_models"),
        ("episodes", "rl_episodes"),
    ]
    if getattr(args, "experiment", None) == "horizon":
        pairs += [
            ("horizons", "horizons"),
            ("experiments", "horizon_experiments"),
            ("model", "horizon_model"),
            ("personas", "horizon_personas"),
            ("horizon_sims", "horizon_sims"),
        ]
    else:
        pairs.append(("experiments", "experiments"))
    return pairs


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def protocol_from_args(args: argparse.Namespace) -> Protocol:
    """The protocol: the paper's (or --quick's) counts with the options given."""
    from framework.experiments.common import PAPER, QUICK, ProtocolError  # keeps `hri --help` fast

    base = QUICK if getattr(args, "quick", False) else PAPER
    options = _options(args)
    try:
        protocol = base.replace(**{field: getattr(args, dest, None) for dest, field in options})
    except ProtocolError as e:
        flags = {field: _flag(dest) for dest, field in options}
        if e.option not in flags:
            raise
        raise ConfigError(f"{flags[e.option]} {e.problem}") from None
    return _validated(protocol)


def _protocol_given(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "quick", False)) or any(
        getattr(args, dest, None) is not None for dest, _ in _options(args)
    )


def _validated(p: Protocol) -> Protocol:
    """Unknown model names fail before any work starts (ConfigError lists the known ones)."""
    from framework.learning.user_models import USER_MODELS  # heavy: sklearn, lightgbm

    for m in (*p.models, *p.adapt_models, p.horizon_model):
        USER_MODELS.get(m)
    return p


def execute(names: list[str] | None, args: argparse.Namespace, command: str) -> int:
    """Run (or with ``--render-only`` render again) ``names``; None: every experiment (for
    ``--render-only``: every one with saved raw results)."""
    if args.scheduler and args.backend != "dask":
        raise ConfigError("--scheduler needs --backend dask")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError("--jobs must be at least 1")
    console = make_console(stderr=True, highlight=True)
    if args.render_only:
        return _render_only(names, args, console)
    from framework.experiments.experiment import NAMES  # keeps `hri --help` fast
    from framework.experiments.suite import run_experiments  # keeps `hri --help` fast

    path, entry = run_experiments(
        list(NAMES) if names is None else names,
        protocol_from_args(args),
        args.out,
        backend=args.backend,
        scheduler=args.scheduler,
        jobs=args.jobs,
        reporter=RichReporter(console, enabled=not args.no_progress),
        command=command,
    )
    console.print(f"[bold]report[/bold]: {path}  ({entry['wall_s']:.1f} s, backend {entry['backend']})")
    return 0


def _render_only(names: list[str] | None, args: argparse.Namespace, console: Console) -> int:
    from framework.experiments.suite import render_experiments, saved_experiments  # keeps `hri --help` fast

    if names is None:
        names = saved_experiments(args.out)
        if not names:
            raise ConfigError(
                f"{args.out}: no saved raw results to render; compute them first (without --render-only)"
            )
    protocol = protocol_from_args(args) if _protocol_given(args) else None
    path, files = render_experiments(names, args.out, protocol=protocol)
    console.print(
        f"[bold]report[/bold]: {path}  (rendered {', '.join(names)} again from the saved raw "
        f"results: {len(files)} files, nothing computed)"
    )
    return 0


def run(args: argparse.Namespace) -> int:
    return execute([args.experiment], args, "hri " + " ".join(sys.argv[1:]))

"""``hri train --data FILE --model NAME --out FILE``: train a user model and evaluate it.

Trains on 75% of the dataset and prints, for the 25% held out (stratified by label, split by
simulation so that rounds of one talk never sit on both sides), accuracy, macro and per-class
F1 and the confusion matrix; then writes the model file with the feature-schema version and
the training metadata (see :mod:`framework.learning.user_models.files`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.cli.console import make_console
from framework.cli.options import parse_key_values, warn_if_pickle
from framework.cli.reporting import RichReporter
from framework.core.errors import ConfigError
from framework.core.registry import OUTLIER_METHODS_GROUP, USER_MODELS_GROUP, entry_point_names
from framework.interaction.features import LABELS
from framework.learning.dataset import read_dataset

if TYPE_CHECKING:
    from rich.table import Table

    from framework.learning.training import Metrics


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a user model on a dataset and evaluate it",
        description="Train user model NAME on 75% of a dataset (CSV from 'hri generate'), print "
        "held-out accuracy, macro and per-class F1 and the confusion matrix, and write "
        "the model file.",
    )
    p.add_argument("--data", type=Path, required=True, metavar="FILE", help="dataset CSV")
    p.add_argument(
        "--model",
        required=True,
        metavar="NAME",
        help=f"user model ({', '.join(entry_point_names(USER_MODELS_GROUP))}, or a plug-in)",
    )
    p.add_argument(
        "--outliers",
        default="none",
        metavar="METHOD",
        help=f"outlier removal before training: {', '.join(entry_point_names(OUTLIER_METHODS_GROUP))}, "
        "or a plug-in (default none)",
    )
    p.add_argument(
        "--outlier-option",
        action="append",
        default=[],
        metavar="K=V",
        help="an option of the outlier method, e.g. contamination=0.02 (repeatable; V parsed as JSON)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="model file to write")
    p.add_argument("--seed", type=int, default=0, help="seed of the split and the model (default 0)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="K=V",
        help="hyper-parameter override, e.g. n_estimators=100 (repeatable; V parsed as JSON)",
    )
    p.add_argument(
        "--all-data", action="store_true", help="train on every row (no held-out split, no metrics)"
    )
    p.add_argument("--json", action="store_true", help="print the metrics as JSON instead of a table")
    p.add_argument("--no-progress", action="store_true", help="no progress display")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from framework.learning.training import train_model  # heavy: sklearn, lightgbm
    from framework.learning.user_models import OUTLIER_METHODS, USER_MODELS, save_model  # heavy: sklearn

    outlier_options = parse_key_values(args.outlier_option, "--outlier-option")
    OUTLIER_METHODS.build(args.outliers, outlier_options)  # a bad name or option: one line, before the data
    USER_MODELS.get(args.model)
    params = parse_key_values(args.param, "--param")
    console = make_console()
    err = make_console(stderr=True)
    ds = read_dataset(args.data)
    try:
        result = train_model(
            ds,
            args.model,
            params,
            outliers=args.outliers,
            outlier_options=outlier_options,
            seed=args.seed,
            test_size=None if args.all_data else 0.25,
            source=str(args.data.resolve()),
            reporter=RichReporter(err, enabled=not args.no_progress and not args.json),
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"cannot train {args.model!r} with {params}: {exc}") from None
    save_model(result.model, args.out, result.metadata)
    warn_if_pickle(args.out)
    meta = result.metadata
    if args.json:
        shown = {k: v for k, v in meta.items() if k not in ("transition", "level")}
        shown["train_seconds"] = result.train_seconds
        print(json.dumps({"model": args.model, "out": str(args.out), **shown}, sort_keys=True))
        return 0
    console.print(
        f"{args.model}: trained on {meta['train_rows']} rows "
        f"({meta['outliers_removed']} outliers removed by {args.outliers}) "
        f"in {result.train_seconds:.1f} s; held out {meta['test_rows']} rows of "
        f"{meta['simulations']} simulations (split by simulation)"
    )
    if result.metrics is not None:
        console.print(metrics_table(result.metrics, title=f"{args.model} on the held-out 25%"))
    console.print(f"wrote {args.out}")
    return 0


def metrics_table(metrics: Metrics, title: str = "held-out metrics") -> Table:
    """A rich table: accuracy, macro F1, per-class F1, and the confusion matrix."""
    from rich.table import Table  # heavy: rich

    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("true \\ predicted")
    for lab in LABELS:
        table.add_column(lab, justify="right")
    table.add_column("F1", justify="right")
    for lab, row in zip(LABELS, metrics.confusion, strict=True):
        table.add_row(lab, *[str(v) for v in row], f"{metrics.f1[lab]:.3f}")
    table.caption = f"{metrics.n} rows  accuracy {metrics.accuracy:.3f}  macro F1 {metrics.macro_f1:.3f}"
    return table

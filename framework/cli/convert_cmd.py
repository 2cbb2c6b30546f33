"""``hri convert-model OLD --out NEW``: rewrite a model file in the current, data-only format.

Model files of format 1 stored every model except LightGBM as a pickle, and loading a pickle
can run arbitrary code, so adaptive-hri now refuses them unless told the file is trusted. This
command loads such a file once - with ``--trust-model``, which says *you* made it - and writes
it as format 2 (plain data, see :mod:`framework.learning.user_models.files`), which loads safely from
then on. The model and its metadata are unchanged (its predictions are the same, bit for bit).
Files that are already data-only (LightGBM, format 2) convert without the flag.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from framework.cli.options import TRUST_HELP, warn_if_pickle
from framework.core.errors import ConfigError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "convert-model",
        help="rewrite a model file in the current data-only format",
        description="Load model file OLD and write it to NEW in the current format (plain data: "
        "safe to load from any source). Old pickled files need --trust-model.",
    )
    p.add_argument("model", type=Path, metavar="OLD", help="model file to convert")
    p.add_argument("--out", type=Path, required=True, metavar="NEW", help="model file to write")
    p.add_argument("--trust-model", action="store_true", help=TRUST_HELP)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from framework.learning.user_models.files import convert_model, read_header  # heavy: sklearn, lightgbm

    if args.out.resolve() == args.model.resolve():
        raise ConfigError("hri convert-model: --out must be a new file, not OLD itself")
    out = convert_model(args.model, args.out, trust=args.trust_model)
    print(f"wrote {out} ({read_header(out)['payload_format']})", file=sys.stderr)
    warn_if_pickle(out)
    return 0

"""``hri compile-model MODEL``: compile a LightGBM model file with lleaves into the cache.

``hri run`` then scores candidates with the compiled trees (same probabilities, ~2x faster;
see :mod:`framework.learning.user_models.compiled`). Without this command the MPC compiles the model
in the background on first use and uses it from the next run on; this command does it now
and reports the time. ``--background`` is what that background process runs: lower CPU
priority, and it exits quietly if another process is already compiling the same model.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from pathlib import Path
from typing import Any

from framework.app.bootstrap import ensure_default_model
from framework.cli.console import make_console
from framework.cli.reporting import RichReporter
from framework.core.errors import ConfigError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "compile-model",
        help="compile a LightGBM model file with lleaves (faster decisions)",
        description="Compile the trees of a LightGBM model file (from 'hri train', or the cached "
        "default model if MODEL is omitted) to machine code with lleaves and cache "
        "it; 'hri run' uses the compiled version automatically.",
    )
    p.add_argument(
        "model", nargs="?", type=Path, metavar="MODEL", help="model file (default: the cached default model)"
    )
    p.add_argument(
        "--background",
        action="store_true",
        help="low CPU priority; skip if another process compiles the same model",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from framework.learning.user_models import load_model  # heavy: sklearn, lightgbm
    from framework.learning.user_models.compiled import (  # heavy: lightgbm, lleaves
        CompiledLightGBM,
        compiled_cache_dir,
        lleaves_available,
    )

    err = make_console(stderr=True)
    if not lleaves_available():
        raise ConfigError("lleaves is not importable (pip install lleaves 'llvmlite<0.45')")
    path = args.model
    if path is None:
        path = ensure_default_model(RichReporter(err, enabled=not args.background))
    if args.background:  # never in the way of a run: the lowest priority, one core
        os.nice(19)
        with contextlib.suppress(AttributeError, OSError):
            os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})
    loaded = load_model(path)
    if getattr(loaded.model, "booster_", None) is None:
        raise ConfigError(f"{path}: a {loaded.model.name!r} model; only LightGBM models compile")
    t0 = time.perf_counter()
    if args.background:
        compiled = CompiledLightGBM.for_model(loaded.model, wait=False)
    else:
        with err.status(f"compiling {path} with lleaves ({loaded.model.booster_.num_trees()} trees)"):
            compiled = CompiledLightGBM.for_model(loaded.model)
    if compiled is None:
        if args.background:
            return 0
        raise ConfigError(f"{path}: lleaves could not reproduce LightGBM's predictions; not compiled")
    what = "already compiled" if compiled.from_cache else f"compiled in {compiled.compile_s:.1f} s"
    err.print(f"{path}: {what} ({time.perf_counter() - t0:.1f} s) -> {compiled_cache_dir()}/{compiled.key}.o")
    return 0

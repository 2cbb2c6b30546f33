"""Run a list of experiments into one output folder and (re)write its report.

This is what ``hri experiment NAME`` and ``hri reproduce`` both call, so the one-command
reproduction and the single experiments run exactly the same code: for each experiment, its
three steps (:mod:`framework.experiments.experiment`) - compute (saving the raw results as
``DIR/<name>/raw.json``), summarise, render - then ``report.md``. :func:`render_experiments`
repeats only the last two, from the saved raw results: nothing is computed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from framework.core.errors import ConfigError
from framework.core.reporter import SILENT, Reporter
from framework.experiments.common import Protocol
from framework.experiments.experiment import NAMES, get, load_raw, raw_path, save_raw
from framework.experiments.report import environment, read_runs, record_run, write_report
from framework.experiments.runner import Runner


def _check(names: Sequence[str]) -> None:
    unknown = [n for n in names if n not in NAMES]
    if unknown:
        raise ConfigError(f"unknown experiment(s) {', '.join(unknown)} (known: {', '.join(NAMES)})")


def run_experiments(
    names: Sequence[str],
    protocol: Protocol,
    out: Path | str,
    *,
    backend: str = "loky",
    scheduler: str | None = None,
    jobs: int | None = None,
    reporter: Reporter = SILENT,
    command: str = "",
) -> tuple[Path, dict[str, Any]]:
    """Run ``names`` in order (cached parts are reused), write ``report.md``; returns (path, run record)."""
    _check(names)
    out = Path(out)
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    load_start = _load()
    t0 = time.perf_counter()
    with Runner(out, backend=backend, scheduler=scheduler, jobs=jobs, reporter=reporter) as runner:
        for name in names:
            exp = get(name)
            raw = save_raw(out, name, exp.compute(protocol, runner))
            exp.render(exp.summarise(raw), out / name)
        entry = {
            "started": started,
            "command": command,
            "commit": environment(out)["commit"],
            "backend": runner.description,
            "wall_s": time.perf_counter() - t0,
            "experiments": list(names),
            "load_average": [load_start, _load()],
            "parts": {
                k: {"computed": v.computed, "reused": v.reused, "wall_s": v.wall_s}
                for k, v in runner.stats.items()
            },
        }
    runs = record_run(out, entry)
    path = write_report(out, protocol.to_dict(), runs=runs)
    return path, entry


def saved_experiments(out: Path | str) -> list[str]:
    """The experiments whose raw results are saved in ``out``, in report order."""
    return [n for n in NAMES if raw_path(Path(out), n).exists()]


def render_experiments(
    names: Sequence[str], out: Path | str, *, protocol: Protocol | None = None
) -> tuple[Path, list[Path]]:
    """Summarise and render ``names`` again from their raw results saved in ``out`` (nothing is
    computed), then rewrite ``report.md``; returns (report path, files written).

    With ``protocol``, every section's saved results must have been computed with it; without,
    the report takes the protocol of the first section's results.
    """
    _check(names)
    if not names:
        raise ConfigError("no experiment to render")
    out = Path(out)
    raws = {name: load_raw(out, get(name)) for name in names}  # every file is read before any is written
    if protocol is not None:
        for name, raw in raws.items():
            if raw.protocol != protocol:
                saved, given = raw.protocol.to_dict(), protocol.to_dict()
                fields = ", ".join(
                    f"{k} {saved[k]!r} (given {given[k]!r})" for k in saved if saved[k] != given[k]
                )
                raise ConfigError(
                    f"{raw_path(out, name)}: computed with another protocol ({fields}); "
                    "render it with its own protocol or compute it again"
                )
    files: list[Path] = []
    for name, raw in raws.items():
        exp = get(name)
        files += exp.render(exp.summarise(raw), out / name)
    report_protocol = protocol if protocol is not None else next(iter(raws.values())).protocol
    return write_report(out, report_protocol.to_dict(), runs=read_runs(out)), files


def _load() -> float:
    """The 1-minute load average (other work on the machine makes runs slower; the report shows it)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:  # pragma: no cover - not on every platform
        return -1.0

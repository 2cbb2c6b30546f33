"""Compare this checkout's benchmark figures with another checkout's, measured in one run.

``python benchmarks/compare.py OTHER_CHECKOUT [--rounds N] [--quick] [--only NAME]`` runs
``benchmarks/run.py`` of both checkouts in turn (this one, the other, this one, ...; each with
its own ``.venv`` if it has one), ``--rounds`` times each, and prints every figure the two have
in common side by side: the median of each, and the median of the per-round ratios (this /
other), so a drift of the machine's speed during the run does not bias the comparison. Figures
where a larger value is better (throughputs, rates) and where a smaller one is (times, sizes)
are told apart by their names' units. Use it to check that a change does not regress.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: Name parts of figures for which larger is better; everything else timed is smaller-is-better.
LARGER_IS_BETTER = ("per_s", "_fps", "speedup", "throughput", "rate", "_hz")


def _python(checkout: Path) -> str:
    venv = checkout / ".venv" / "bin" / "python"
    return str(venv) if venv.exists() else sys.executable


def _run(checkout: Path, extra: list[str]) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "figures.json"
        proc = subprocess.run(
            [_python(checkout), str(checkout / "benchmarks" / "run.py"), *extra, "--out", str(out)],
            cwd=checkout,
            capture_output=True,
            text=True,
        )
        if not out.exists():
            raise SystemExit(f"error: the benchmarks of {checkout} failed:\n{proc.stderr[-2000:]}")
        figures: dict[str, float] = json.loads(out.read_text(encoding="utf-8"))
        return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "other", type=Path, help="the other checkout (e.g. a git worktree of the base commit)"
    )
    parser.add_argument("--rounds", type=int, default=3, help="runs of each checkout (default 3)")
    parser.add_argument("--quick", action="store_true", help="the benchmarks' smaller workloads")
    parser.add_argument("--only", action="append", default=[], metavar="NAME", help="only bench_NAME")
    args = parser.parse_args(argv)
    extra = (["--quick"] if args.quick else []) + [f"--only={n}" for n in args.only]
    mine: list[dict[str, float]] = []
    theirs: list[dict[str, float]] = []
    for i in range(args.rounds):
        print(f"round {i + 1}/{args.rounds}: this checkout, then {args.other}", file=sys.stderr)
        mine.append(_run(ROOT, extra))
        theirs.append(_run(args.other.resolve(), extra))
    common = sorted(set.intersection(*(set(f) for f in mine + theirs)))
    rows = []
    for name in common:
        if name.endswith(("_target", "_target_met")) or name.endswith("_failed"):
            continue
        a = [float(f[name]) for f in mine]
        b = [float(f[name]) for f in theirs]
        ratios = [x / y for x, y in zip(a, b, strict=True) if y]
        ratio = statistics.median(ratios) if ratios else float("nan")
        better = "larger" if any(k in name for k in LARGER_IS_BETTER) else "smaller"
        rows.append((name, statistics.median(a), statistics.median(b), ratio, better))
    width = max((len(r[0]) for r in rows), default=10)
    print(f"| {'figure':<{width}} | this | other | this/other (median of rounds) | better |")
    print(f"|{'-' * (width + 2)}|---:|---:|---:|---|")
    for name, a_med, b_med, ratio, better in rows:
        print(f"| {name:<{width}} | {a_med:.4g} | {b_med:.4g} | {ratio:.3f} | {better} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Run every benchmark: ``python benchmarks/run.py [--quick] [--only NAME] [--out FILE]``.

Discovers ``benchmarks/bench_*.py``; each exposes ``run(quick: bool = False) -> dict[str,
float]`` returning named figures (plus ``<figure>_target`` / ``<figure>_target_met`` entries
where there is a target). All benchmarks run in this one process, one after the other. The
merged figures are printed as one JSON object on stdout (and written to ``--out``); a human
table goes to stderr. A benchmark that fails is reported as ``<name>_failed: 1`` and makes the
exit code 1.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
import traceback
from pathlib import Path
from types import ModuleType

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def discover(only: list[str] | None = None) -> list[tuple[str, Path]]:
    """``(name, path)`` of every ``bench_<name>.py``, sorted; ``only`` filters by name."""
    found = sorted((p.stem.removeprefix("bench_"), p) for p in HERE.glob("bench_*.py"))
    if only:
        wanted = {o.removeprefix("bench_").removesuffix(".py") for o in only}
        unknown = wanted - {n for n, _ in found}
        if unknown:
            raise SystemExit(
                f"error: no benchmark named {', '.join(sorted(unknown))} "
                f"(available: {', '.join(n for n, _ in found)})"
            )
        found = [(n, p) for n, p in found if n in wanted]
    return found


def _load(name: str, path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"hri_bench_{name}", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _fmt(v: float) -> str:
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return str(v)
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.4g}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller workloads (a smoke run)")
    parser.add_argument(
        "--only", action="append", default=None, metavar="NAME", help="run only bench_NAME.py (repeatable)"
    )
    parser.add_argument("--out", type=Path, default=None, metavar="FILE", help="also write the JSON here")
    args = parser.parse_args(argv)
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))

    figures: dict[str, float] = {}
    rows: list[tuple[str, str, str]] = []
    failed = False
    for name, path in discover(args.only):
        t0 = time.perf_counter()
        try:
            result = _load(name, path).run(quick=args.quick)
        except Exception as exc:  # noqa: BLE001 - one failing benchmark must not hide the others
            traceback.print_exc(file=sys.stderr)
            print(f"benchmark {name} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            figures[f"{name}_failed"] = 1.0
            rows.append((name, f"{name}_failed", "1"))
            failed = True
            continue
        elapsed = time.perf_counter() - t0
        for key, value in result.items():
            full = key if key not in figures else f"{name}.{key}"
            figures[full] = float(value)
            rows.append((name, full, _fmt(float(value))))
        rows.append((name, f"({name} took)", f"{elapsed:.2f} s"))

    width = max((len(r[1]) for r in rows), default=10)
    for bench, key, value in rows:
        print(f"{bench:<12} {key:<{width}}  {value:>14}", file=sys.stderr)
    text = json.dumps(figures, indent=2, sort_keys=True)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n", encoding="utf-8")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

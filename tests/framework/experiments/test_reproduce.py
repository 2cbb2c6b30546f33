"""``hri reproduce --quick`` end to end (the CI check): report structure, figures, data, resume,
and one section re-rendered or recomputed on its own.

No test here knows any result figure: they check that every claim has a verdict from the
allowed set, that the verdicts are the ones the criteria give on the saved raw results, that
every referenced figure is a real PNG and every CSV parses, that a second run reuses the cache,
that re-rendering from the saved raw results (or recomputing one section) gives the same bytes,
and that the statistics step is pure.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import pytest

from framework.experiments import timing
from framework.experiments.claims import EXPECTED_CLAIMS, VERDICTS
from framework.experiments.experiment import EXPERIMENTS, NAMES, get, load_raw

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
#: two `hri reproduce --quick` runs (about 1.5 min on an idle 2-core machine) in the module fixture:
#: the bounds only catch a hang, generous enough for a machine loaded several times over
pytestmark = pytest.mark.timeout(2400)


def _hri(*args: str, timeout: float = 1200) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "framework.cli.main", *args], capture_output=True, text=True, timeout=timeout
    )
    return proc, time.perf_counter() - t0


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("reproduce") / "out"
    first, t_first = _hri("reproduce", "--quick", "--out", str(out), "--jobs", "2", "--no-progress")
    assert first.returncode == 0, first.stderr[-3000:]
    second, t_second = _hri("reproduce", "--quick", "--out", str(out), "--jobs", "2", "--no-progress")
    assert second.returncode == 0, second.stderr[-3000:]
    return {
        "out": out,
        "t_first": t_first,
        "t_second": t_second,
        "report": (out / "report.md").read_text(encoding="utf-8"),
    }


def test_report_has_every_section(quick_run: dict[str, Any]) -> None:
    report = quick_run["report"]
    assert "not the authors' data" in report
    for heading in (
        "## Claims and verdicts",
        "### Verdict criteria",
        "## Where this reproduction differs",
        "## Environment",
    ):
        assert heading in report
    for n, e in enumerate(EXPERIMENTS, 1):
        assert f"## {n}. {e.heading}" in report
        assert (quick_run["out"] / e.name / "section.json").exists()
        assert (quick_run["out"] / e.name / "raw.json").exists()
    assert "Quick run" in report
    assert re.search(r"\d+ cores", report)


def _claim_rows(report: str) -> list[list[str]]:
    table = report.split("## Claims and verdicts", 1)[1].split("### Verdict criteria", 1)[0]
    rows = [line for line in table.splitlines() if re.match(r"^\| \d+ \|", line)]
    return [[c.strip() for c in re.split(r"(?<!\\)\|", r)[1:-1]] for r in rows]


def test_every_claim_row_has_an_allowed_verdict(quick_run: dict[str, Any]) -> None:
    rows = _claim_rows(quick_run["report"])
    papers = [r[2] for r in rows]
    for _, _, paper in EXPECTED_CLAIMS:
        assert paper in papers
    for r in rows:
        verdict = r[4].strip("*")
        assert verdict in VERDICTS
        # the quick run runs everything: no claim may be left unevaluated
        assert verdict != "not evaluated", r
        assert r[3] and r[5]  # our figure and the reason are filled in


def test_verdicts_are_the_criteria_applied_to_the_saved_raw_results(quick_run: dict[str, Any]) -> None:
    out = quick_run["out"]
    rows = {r[2]: r[4].strip("*") for r in _claim_rows(quick_run["report"])}
    n = 0
    for name in NAMES:
        exp = get(name)
        for claim in exp.claims(exp.summarise(load_raw(out, exp))):
            assert rows[claim.paper] == claim.verdict
            n += 1
    assert n >= len(EXPECTED_CLAIMS)


def test_every_referenced_png_is_valid(quick_run: dict[str, Any]) -> None:
    out = quick_run["out"]
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", quick_run["report"])
    assert len(images) >= 7
    for rel in images:
        path = out / rel
        assert path.read_bytes()[:8] == PNG_MAGIC, rel
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100


def test_every_csv_parses(quick_run: dict[str, Any]) -> None:
    out = quick_run["out"]
    links = re.findall(r"\[`([^`]+\.csv)`\]", quick_run["report"])
    assert len(links) >= 6
    for rel in links:
        with (out / rel).open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        assert len(rows) >= 2, rel
        width = len(rows[0])
        assert all(len(r) == width for r in rows), rel
        # the last column of every data file is a number
        for r in rows[1:]:
            float(r[-1])


def test_second_run_reuses_every_finished_part(quick_run: dict[str, Any]) -> None:
    runs = json.loads((quick_run["out"] / "runs.json").read_text(encoding="utf-8"))
    assert len(runs) == 2
    first, second = runs
    assert sum(p["computed"] for p in first["parts"].values()) > 0
    assert all(p["computed"] == 0 for p in second["parts"].values()), second["parts"]


def test_bad_arguments_are_one_line_errors(tmp_path: Path) -> None:
    proc, _ = _hri(
        "experiment", "evaluate", "--out", str(tmp_path), "--models", "lgbm,nosuchmodel", "--quick"
    )
    assert proc.returncode == 2
    assert "nosuchmodel" in proc.stderr and "Traceback" not in proc.stderr
    proc, _ = _hri("reproduce", "--quick", "--out", str(tmp_path), "--scheduler", "tcp://127.0.0.1:1")
    assert proc.returncode == 2 and "--backend dask" in proc.stderr
    # a protocol count out of range names the option's flag (the library names the protocol field)
    proc, _ = _hri("experiment", "adapt", "--quick", "--out", str(tmp_path), "--base-samples", "-1")
    assert proc.returncode == 2 and "--base-samples must be >= 0" in proc.stderr, proc.stderr
    # nothing saved yet: nothing to re-render
    proc, _ = _hri("reproduce", "--out", str(tmp_path / "empty"), "--render-only")
    assert proc.returncode == 2 and "no saved raw results" in proc.stderr and "Traceback" not in proc.stderr


def test_timing_adds_the_compiled_lightgbm_row_beyond_the_claims(quick_run: dict[str, Any]) -> None:
    pytest.importorskip("lleaves")
    section = json.loads((quick_run["out"] / "timing" / "section.json").read_text(encoding="utf-8"))
    assert timing.COMPILED in section["beyond_paper"]
    assert timing.COMPILED not in section["summary"]  # the claims read the paper's rows only
    rows = {r["model"] for r in csv.DictReader((quick_run["out"] / "timing" / "decision_times.csv").open())}
    assert timing.COMPILED in rows and "lgbm" in rows
    assert any("compiled with lleaves" in f for f in section["findings"])


# --------------------------------------------------------------------------- one section on its own

#: what a section writes that must come out byte for byte the same (figures may differ in bytes)
DATA_SUFFIXES = (".json", ".csv")


def _snapshot(out: Path) -> dict[str, tuple[bytes, int]]:
    """Bytes and modification time of every section file and of the report (not the cache)."""
    files = [out / "report.md"] + [p for name in NAMES for p in sorted((out / name).iterdir())]
    return {str(p.relative_to(out)): (p.read_bytes(), p.stat().st_mtime_ns) for p in files}


def _report_body(report: bytes) -> list[str]:
    return [line for line in report.decode().splitlines() if not line.startswith("Report written ")]


@pytest.fixture(scope="module")
def copied_run(quick_run: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the quick run's folder (the tests below rewrite sections in it)."""
    out = tmp_path_factory.mktemp("copy") / "out"
    shutil.copytree(quick_run["out"], out)
    return out


def _runs(out: Path) -> list[dict[str, Any]]:
    return list(json.loads((out / "runs.json").read_text(encoding="utf-8")))


def test_render_only_rewrites_every_section_with_the_same_bytes(copied_run: Path) -> None:
    before, runs = _snapshot(copied_run), _runs(copied_run)
    proc, _ = _hri("reproduce", "--out", str(copied_run), "--render-only")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "nothing computed" in proc.stderr
    after = _snapshot(copied_run)
    assert after.keys() == before.keys()
    for rel, (data, mtime) in before.items():
        if rel.endswith(DATA_SUFFIXES) and not rel.endswith("raw.json"):
            assert after[rel][1] != mtime, f"{rel} was not written again"
            assert after[rel][0] == data, f"{rel} differs after re-rendering"
        if rel.endswith("raw.json"):
            assert after[rel] == (data, mtime), f"{rel} must only be read"
        if rel.endswith(".png"):
            assert after[rel][0][:8] == PNG_MAGIC
    assert _report_body(after["report.md"][0]) == _report_body(before["report.md"][0])
    assert _runs(copied_run) == runs  # no run is recorded: nothing was computed


def test_render_only_one_experiment_touches_only_its_section(copied_run: Path) -> None:
    before = _snapshot(copied_run)
    proc, _ = _hri("experiment", "evaluate", "--out", str(copied_run), "--render-only", "--quick")
    assert proc.returncode == 0, proc.stderr[-3000:]
    after = _snapshot(copied_run)
    for rel, (data, mtime) in before.items():
        if rel == "evaluate/raw.json" or not rel.startswith("evaluate/"):
            assert rel == "report.md" or after[rel] == (data, mtime), f"{rel} was touched"
        else:
            assert after[rel][1] != mtime, f"{rel} was not written again"
            assert not rel.endswith(DATA_SUFFIXES) or after[rel][0] == data, f"{rel} differs"
    # protocol options must match the saved results: one line naming the file and the option
    proc, _ = _hri("experiment", "evaluate", "--out", str(copied_run), "--render-only", "--experiments", "5")
    assert proc.returncode == 2 and "evaluate/raw.json" in proc.stderr and "experiments" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_only_recomputes_one_section_with_the_same_bytes(copied_run: Path) -> None:
    # LightGBM's simulated talks are computed again (all of them would take a while on a loaded machine)
    removed = list((copied_run / "cache" / "evaluate").glob("*/lgbm-h1-*.json"))
    assert removed
    for unit in removed:
        unit.unlink()
    before = _snapshot(copied_run)
    proc, _ = _hri(
        "reproduce", "--quick", "--out", str(copied_run), "--only", "evaluate", "--jobs", "2", "--no-progress"
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    after = _snapshot(copied_run)
    for rel, (data, mtime) in before.items():
        if not rel.startswith("evaluate/"):
            assert rel == "report.md" or after[rel] == (data, mtime), f"{rel} was touched"
        else:
            assert after[rel][1] != mtime, f"{rel} was not written again"
            # raw.json holds the decisions' wall-clock times, computed again: they differ
            if rel.endswith(DATA_SUFFIXES) and rel != "evaluate/raw.json":
                assert after[rel][0] == data, f"{rel} differs after recomputing"
    last = _runs(copied_run)[-1]
    assert last["experiments"] == ["evaluate"] and last["parts"]["evaluate"]["computed"] == len(removed)


PURITY_CHECK = """
import builtins, io, json, os, sys, tempfile
from dataclasses import asdict
from pathlib import Path
import scipy.stats  # imported before the file functions are taken away (an import reads files)
from framework.experiments.experiment import NAMES, get, load_raw
from framework.experiments.runner import to_json

out = Path(sys.argv[1])
exps = [get(n) for n in NAMES]
raws = [load_raw(out, e) for e in exps]
copies = [json.dumps(r.to_dict(), sort_keys=True) for r in raws]

def refuse(*args, **kwargs):
    raise AssertionError(f"summarise touched a file: {args[:1]}")

for mod, name in ((builtins, "open"), (io, "open"), (os, "open"), (os, "replace"), (os, "remove"),
                  (os, "unlink"), (os, "mkdir"), (os, "makedirs"), (tempfile, "mkstemp")):
    setattr(mod, name, refuse)
for e, raw, copy in zip(exps, raws, copies):
    first, second = e.summarise(raw), e.summarise(raw)
    a, b = (json.dumps(to_json(asdict(s)), sort_keys=True) for s in (first, second))
    assert a == b, e.name
    assert json.dumps(raw.to_dict(), sort_keys=True) == copy, f"{e.name}: summarise changed its input"
    e.claims(first)
assert "matplotlib" not in sys.modules, "summarise imported matplotlib"
print("pure", len(exps))
"""


def test_summarise_is_pure(quick_run: dict[str, Any]) -> None:
    """The same raw results give the same summary, and summarising reads and writes no file."""
    proc = subprocess.run(
        [sys.executable, "-c", PURITY_CHECK, str(quick_run["out"])],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == f"pure {len(NAMES)}"

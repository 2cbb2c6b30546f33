"""``DIR/report.md``: every table and figure, the paper's claims next to ours, with verdicts.

The report is assembled from the ``section.json`` each experiment writes into ``DIR/<name>/``,
so it can be rebuilt at any time (``hri experiment ... --out DIR`` rewrites it after each
experiment; ``hri reproduce`` after all of them). The claims table has one row per claim of
SPEC section 9 (:data:`EXPECTED_CLAIMS`); a claim whose experiment has not been run is listed as
``not evaluated``. Verdicts are computed by the experiment modules from the data with the
criterion printed next to each; this module only lays them out.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from framework.core.files import atomic_write
from framework.experiments.claims import EXPECTED_CLAIMS, FAILS, HOLDS, NOT_EVALUATED, PARTLY, Claim
from framework.experiments.experiment import EXPERIMENTS
from framework.experiments.output import SECTION_FILE
from framework.experiments.runner import to_json, write_json_atomic

DISCLAIMER = (
    "**This is a reproduction with a different simulated user, not the authors' data.** The paper's "
    "simulator (its Markov gaze models, emotion model and 70-rule expert system, fitted to the authors' "
    "earlier experiments with people) is not published; this project re-implements it from the paper's "
    "description (SPEC sections 5-7). The user models, the MPC decision module and the protocols follow "
    "the paper, but every number below comes from our simulated user, so absolute values (F1, rewards, "
    "times) are not comparable with the paper's, and a claim can fail here because our simulated person "
    "differs from theirs. Verdicts test the *shape* of each claim (orderings, ratios, significance), with "
    "the criterion stated next to each."
)

PACKAGES: tuple[str, ...] = (
    "numpy",
    "scipy",
    "scikit-learn",
    "lightgbm",
    "joblib",
    "dask",
    "distributed",
    "gymnasium",
    "matplotlib",
    "durable_rules",
    "rich",
    "adaptive-hri",
)


def load_sections(out: Path) -> dict[str, dict[str, Any]]:
    """The ``section.json`` of every experiment present in ``out``."""
    sections = {}
    for e in EXPERIMENTS:
        path = Path(out) / e.name / SECTION_FILE
        if path.exists():
            sections[e.name] = json.loads(path.read_text(encoding="utf-8"))
    return sections


def all_claims(sections: dict[str, dict[str, Any]]) -> list[Claim]:
    """One claim per :data:`EXPECTED_CLAIMS` row, ``not evaluated`` where it was not produced."""
    found = {d["id"]: Claim.from_dict(d) for s in sections.values() for d in s.get("claims", [])}
    out = []
    for cid, exp, paper in EXPECTED_CLAIMS:
        if cid in found:
            out.append(found.pop(cid))
        else:
            why = (
                "experiment not run" if exp not in sections else "not computable from the data (see section)"
            )
            out.append(
                Claim(
                    id=cid,
                    experiment=exp,
                    paper=paper,
                    ours="-",
                    verdict=NOT_EVALUATED,
                    criterion="-",
                    reason=why,
                )
            )
    out.extend(found.values())  # claims an experiment adds beyond the SPEC table
    return out


def environment(out: Path) -> dict[str, Any]:
    versions = {}
    for pkg in PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = "not installed"
    commit = ""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cores": os.cpu_count(),
        "versions": versions,
        "commit": commit or "unknown",
    }


def read_runs(out: Path) -> list[dict[str, Any]]:
    """The invocations recorded in ``DIR/runs.json`` (none if it is missing or unreadable)."""
    path = Path(out) / "runs.json"
    if not path.exists():
        return []
    try:
        return list(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError):
        return []


def record_run(out: Path, entry: dict[str, Any]) -> list[dict[str, Any]]:
    """Append one invocation (what it computed, reused, how long) to ``DIR/runs.json``."""
    runs = [*read_runs(out), entry]
    # in the order of the parts run: the report lists them so, whenever it is written again
    write_json_atomic(Path(out) / "runs.json", runs, sort_keys=False)
    return runs


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def write_report(out: Path, protocol: dict[str, Any], *, runs: list[dict[str, Any]] | None = None) -> Path:
    """Write ``out/report.md`` from the sections present; returns its path."""
    out = Path(out)
    protocol = to_json(protocol)  # tuples -> lists, as in the sections read back from JSON
    sections = load_sections(out)
    claims = all_claims(sections)
    counts = {v: sum(c.verdict == v for c in claims) for v in (HOLDS, PARTLY, FAILS, NOT_EVALUATED)}
    env = environment(out)
    L: list[str] = []
    L.append("# Reproduction of the paper's experiments")
    L.append("")
    L.append(
        "Paper: *Personalization of robot behavior using Model Predictive Control* (Applied Sciences 2024, "
        "14(24), 11805), sections 4.2-4.4."
    )
    L.append("")
    L.append(DISCLAIMER)
    L.append("")
    if protocol.get("quick"):
        L.append(
            "**Quick run (`--quick`)**: counts and estimator numbers are far below the paper's protocol; "
            "this run "
            "checks the pipeline, its verdicts are not evidence either way. Run `hri reproduce --out DIR` "
            "for the paper's protocol."
        )
        L.append("")
    L.append("## Claims and verdicts")
    L.append("")
    L.append(
        f"{counts[HOLDS]} hold, {counts[PARTLY]} partly hold, {counts[FAILS]} do not hold, "
        f"{counts[NOT_EVALUATED]} not evaluated (of {len(claims)})."
    )
    L.append("")
    L.append("| # | experiment | the paper's claim | our figure | verdict | reason |")
    L.append("|---|---|---|---|---|---|")
    for i, c in enumerate(claims, 1):
        L.append(
            f"| {i} | {c.experiment} | {_cell(c.paper)} | {_cell(c.ours)} | **{c.verdict}** | "
            f"{_cell(c.reason)} |"
        )
    L.append("")
    L.append("### Verdict criteria")
    L.append("")
    L.append(
        "Each verdict is computed from the data by the rule below (the code is in "
        "`framework/experiments/<experiment>.py`, function `claims`); no verdict is written by hand."
    )
    L.append("")
    for i, c in enumerate(claims, 1):
        L.append(f"{i}. `{c.id}`: {c.criterion}")
    L.append("")
    for n, e in enumerate(EXPERIMENTS, 1):
        name = e.name
        L.append(f"## {n}. {e.heading}")
        L.append("")
        s = sections.get(name)
        if s is None:
            L.append(f"Not run. Run `hri experiment {name} --out {out}` (or `hri reproduce`).")
            L.append("")
            continue
        L.append(f"**Protocol.** {s.get('protocol', '')}")
        L.append("")
        own = s.get("protocol_params")
        if own is not None and own != protocol:
            diff = {k: v for k, v in own.items() if protocol.get(k) != v}
            L.append(
                f"*This section was computed by an earlier run with a different protocol "
                f"({json.dumps(diff)}); "
                "re-run the experiment to bring it in line.*"
            )
            L.append("")
        if s.get("plateau_definition"):
            L.append(f"**Plateau.** {s['plateau_definition']}")
            L.append("")
        for t in s.get("tables", []):
            L.append(f"**{t['title']}**")
            L.append("")
            L.append(t["markdown"])
            L.append("")
        for f in s.get("figures", []):
            L.append(f"![{f['title']}]({f['path']})")
            L.append("")
        if s.get("findings"):
            L.append("**Findings** (no claim in the paper to check):")
            L.append("")
            for f in s["findings"]:
                L.append(f"- {f}")
            L.append("")
        sec_claims = [c for c in claims if c.experiment == name]
        if sec_claims:
            L.append("**Verdicts.**")
            L.append("")
            for c in sec_claims:
                L.append(f"- {c.paper}: **{c.verdict}** - {c.ours}. {c.reason}.")
            L.append("")
        if s.get("csv"):
            L.append("Data: " + ", ".join(f"[`{p}`]({p})" for p in s["csv"]))
            L.append("")
    L.append("## Where this reproduction differs from the paper")
    L.append("")
    for line in _differences(sections, protocol):
        L.append(f"- {line}")
    L.append("")
    L.append("## Environment")
    L.append("")
    L.append(
        f"- Python {env['python']} on {env['platform']} ({env['machine']}), {env['cores']} cores; commit "
        f"{env['commit']} (when the report was written; each run below names its own)"
    )
    L.append("- " + ", ".join(f"{k} {v}" for k, v in env["versions"].items()))
    L.append(f"- Protocol (counts and seeds): `{json.dumps(protocol, sort_keys=True)}`")
    for r in runs or []:
        parts = ", ".join(
            f"{k}: {v['computed']} computed / {v['reused']} reused in {v['wall_s']:.1f} s"
            for k, v in r.get("parts", {}).items()
        )
        load = r.get("load_average")
        load_s = (
            f", 1-min load average {load[0]} at start / {load[1]} at end on {env['cores']} cores"
            if load
            else ""
        )
        commit = f", commit {r['commit']}" if r.get("commit") else ""
        L.append(
            f"- Run {r.get('started', '')}: `{r.get('command', '')}`{commit}, "
            f"backend {r.get('backend', '')}, wall time {r.get('wall_s', 0.0):.1f} s{load_s} ({parts})"
        )
    L.append("")
    L.append(f"Report written {time.strftime('%Y-%m-%d %H:%M:%S')}.")
    path = out / "report.md"
    return atomic_write(path, "\n".join(L) + "\n", fsync=False)


def _differences(sections: dict[str, dict[str, Any]], protocol: dict[str, Any]) -> list[str]:
    out = [
        "The simulated user is ours (persona files, Markov gaze and emotion models, a durable_rules expert "
        "system written from the paper's description); the paper's generator parameters and rules are not "
        "published.",
        "The MPC module's cost is the expected quality of the predicted reaction (good = +1, neutral = 0, "
        "bad = -1); the paper names its goal (positive emotion and focus) without a formula. The reward of "
        "Eq. 1 (the paper's coefficients) is what every experiment reports.",
        "Significance tests are ours (the paper does not name its test): Kruskal-Wallis with Holm-corrected "
        "pairwise Mann-Whitney U, Cliff's delta, bootstrap CIs.",
        "Timing is the wall time of the decision module's `decide` (14 candidates in one batched model call) "
        "on this machine, not on the authors' servers.",
    ]
    comp = sections.get("compare")
    if comp and comp.get("label_counts"):
        lc = comp["label_counts"]
        total = max(1, sum(lc.values()))
        out.append(
            "Label distribution of our base dataset: "
            + ", ".join(f"{k} {v / total:.0%}" for k, v in lc.items())
            + " (the paper does not report its own)."
        )
    if protocol.get("base_samples") is not None and "adapt" in sections:
        out.append(
            f"Adaptation bootstraps {protocol['base_samples']} base rows per retraining (the paper does not "
            "give the number); the ensemble variant runs with LightGBM only (its cost grows per talk)."
        )
    if protocol.get("model_params"):
        out.append(f"Hyper-parameters differ from the paper's: {protocol['model_params']}.")
    out.append(_rules_difference())
    out.append(
        "Outlier removal: Isolation Forest and Local Outlier Factor run at a fixed contamination of 1% "
        "(the paper sets their outlier fractions after its references [17] and [18], without giving the "
        "numbers); the One-class SVM uses 0.01 as in the paper."
    )
    if "evaluate" in sections:
        clean = ", ".join(protocol.get("clean_models") or []) or "none"
        out.append(
            f"Fig. 5 evaluates the models trained on cleaned data for {clean} only (the paper evaluates the "
            "cleaned models too; the other models' cleaned variants are scored in Tables 3-5 only, to keep "
            "the protocol's cost down)."
        )
    if "adapt" in sections:
        out.append(
            "Fig. 7 is plotted per decision (the mean of Eq. 1 over a talk's 12 decisions) while Fig. 5 sums "
            "Eq. 1 per talk, so the two scales are 12x apart. The Fig. 7 reproduction ('retrain', and the "
            "'ensemble' variant) adapts with the paper's greedy MPC (no exploration); the 'explore' row "
            "(optimistic exploration 0.5 of the adaptation module, the default of `hri run --adapt`) is "
            "beyond the paper and not judged."
        )
    if "horizon" in sections:
        out.append(
            "The horizon study is beyond the paper: it adds three personas of ours (lively, steady, "
            "contrast: non-additive comfort or a dislike of changes), a second MPC objective (predicted "
            "levels, dynamic programming) and common random numbers in the simulated person (per-round "
            "random streams) so that its paired comparisons measure the decisions; the paper's experiments "
            "use one stream per talk."
        )
    return out


def _rules_difference() -> str:
    """The rule counts of the shipped personas' expert systems (the paper's has 70) and their
    dead rules (emitting facts that no rule uses)."""
    from simulator.expert_system.engine import rules_path  # heavy: durable_rules
    from simulator.expert_system.language import load_rules  # heavy: durable_rules

    parts = []
    for name in ("talkative", "reserved", "anxious"):
        try:
            rf = load_rules(rules_path(name))
        except Exception as exc:  # pragma: no cover - a broken rule file fails its own tests
            parts.append(f"{name}: unreadable ({exc})")
            continue
        dead = rf.dead_rules()
        parts.append(
            f"{name} {len(rf.rules)} rules"
            + (f" ({len(dead)} dead: {', '.join(r.name for r in dead)})" if dead else "")
        )
    return (
        "The expert systems have more rules than the paper's 70: " + "; ".join(parts) + ". A dead rule emits "
        "a fact that no other rule uses, so it never changes a label; they are kept (removing them changes "
        "no label, only the rule count and the traces) and listed here."
    )

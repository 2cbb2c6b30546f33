"""Fig. 6 of the paper: how long ``adaptive_decision`` takes with each user model.

Protocol: ``Protocol.interactions`` decisions per model (3600 = 300 talks x 12 rounds, the
paper's count) in simulated talks exactly as in the evaluation (MPC, horizon 1), timing each
call of the decision module's ``decide`` (predict the reaction to all 14 actions in one batched
model call, then pick the best: the paper's ``adaptive_decision`` + ``get_best_action``) with
``time.perf_counter``. The models are timed **one after another in one process** (the part runs
with one job whatever ``--jobs`` says), so they do not compete for the two cores; other load on
the machine still shows up as outliers, which is why the report gives medians and p99.
Model size = the saved model file. LightGBM is timed with its own booster, as in the paper
(the experiments pin ``compiled="never"``, so a compiled copy in the user's data directory
cannot change the figure); when lleaves is installed, an extra row beyond the paper times the
same model compiled (``compiled="always"``), which is what ``hri run`` uses by default once its
background compile is done. The claims read only the paper's rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from framework.experiments.claims import Claim, grade, paper_claim
from framework.experiments.common import MODEL_TITLES, Protocol, model_file, trained_models
from framework.experiments.evaluate import run_talks
from framework.experiments.experiment import Experiment, RawResults, SectionSummary
from framework.experiments.output import relative, write_csv
from framework.experiments.runner import Runner, Unit
from framework.experiments.stats import SampleStats, describe

NAME = "timing"
#: Models with learned structure (the baselines random / one_rule are excluded from "fastest learned").
LEARNED = ("dt", "rf", "adaboost", "lgbm", "knn")
#: "LGBM close to the fastest": median within this factor of the fastest learned model (partly: 5x).
CLOSE_FACTOR = 2.0
#: "RF about 4x slower than LGBM": a mean ratio within a factor RF_RATIO_BAND of 4 holds; RF slower
#: by at least RF_RATIO_PARTIAL but outside that band (e.g. 19x) partly holds.
RF_RATIO_PAPER, RF_RATIO_BAND, RF_RATIO_PARTIAL = 4.0, 1.5, 1.5
#: "LGBM model over 10x smaller than RF": size ratio >= 10 holds, >= 3 partly.
SIZE_FULL, SIZE_PARTIAL = 10.0, 3.0


#: The extra row beyond the paper: LightGBM compiled with lleaves (what ``hri run`` scores with
#: once its background compile is done). Not part of any claim: the paper timed LightGBM's own
#: predict, which is the ``lgbm`` row.
COMPILED = "lgbm-compiled"


def timing_unit(
    model_path: str,
    talks: int,
    seed: int,
    persona: str,
    rounds: int,
    interactions: int,
    compiled: str = "never",
) -> dict[str, Any]:
    r = run_talks(model_path, 0, talks, seed, persona, rounds, 1, compiled=compiled)
    return {"decision_ms": r["decision_ms"][:interactions]}


def _compiled_row(p: Protocol) -> bool:
    from framework.learning.user_models.compiled import lleaves_available  # heavy: sklearn, lightgbm

    return "lgbm" in p.models and lleaves_available()


@dataclass(frozen=True)
class TimingRaw(RawResults):
    #: the decision times (ms) of every row: the paper's models, then the extra rows, in table order
    decision_ms: dict[str, list[float]]
    #: the size of each model's saved file (trained without outlier removal)
    size_bytes: dict[str, int]


class ExtraTiming(SampleStats):
    """A row beyond the paper (not judged): decision time statistics and their total."""

    total_s: float


class ModelTiming(ExtraTiming):
    """A model of the paper: decision time statistics, their total and the model file's size."""

    size_mb: float


@dataclass(frozen=True)
class TimingSummary(SectionSummary):
    #: the table's rows (models, then the extra rows) and their decision times (ms)
    decision_ms: dict[str, list[float]]
    #: the paper's models (what the claims read)
    summary: dict[str, ModelTiming]
    #: the rows beyond the paper
    beyond_paper: dict[str, ExtraTiming]
    findings: list[str]


class Timing(Experiment[TimingRaw, TimingSummary]):
    name = NAME
    title = "Decision time per model (paper Fig. 6)"
    raw_type = TimingRaw

    def compute(self, protocol: Protocol, runner: Runner) -> TimingRaw:
        """Time every model's decisions, one model after another in one job."""
        p = protocol
        talks = -(-p.interactions // p.rounds)
        units = [
            Unit(
                m,
                timing_unit,
                {
                    "model_path": str(model_file(runner, p, m)),
                    "talks": talks,
                    "seed": p.seed + 1,
                    "persona": p.persona,
                    "rounds": p.rounds,
                    "interactions": p.interactions,
                },
            )
            for m in p.models
        ]
        if _compiled_row(p):
            units.append(
                Unit(COMPILED, timing_unit, {**units[p.models.index("lgbm")].kwargs, "compiled": "always"})
            )
        params = {
            "interactions": p.interactions,
            "rounds": p.rounds,
            "seed": p.seed,
            "persona": p.persona,
            "sims": p.sims,
            "model_params": {k: dict(v) for k, v in sorted(p.model_params.items())},
        }
        results = runner.run(NAME, params, units, jobs=1, label="timing: decisions per model (one at a time)")
        trained = trained_models(runner, p, p.models, ("none",))
        rows = [*p.models, *([COMPILED] if COMPILED in results else [])]
        return TimingRaw(
            protocol=p,
            decision_ms={m: results[m]["decision_ms"] for m in rows},
            size_bytes={m: trained[f"{m}-none"]["size_bytes"] for m in p.models},
        )

    def summarise(self, raw: TimingRaw) -> TimingSummary:
        p = raw.protocol
        times = {m: np.asarray(t) for m, t in raw.decision_ms.items()}
        summary = {
            m: ModelTiming(
                **describe(times[m]), total_s=float(times[m].sum() / 1000.0), size_mb=raw.size_bytes[m] / 1e6
            )
            for m in p.models
        }
        # beyond the paper (kept out of `summary`, which the claims read)
        extra: dict[str, ExtraTiming] = {}
        findings: list[str] = []
        if COMPILED in times:
            t = times[COMPILED]
            extra[COMPILED] = ExtraTiming(**describe(t), total_s=float(t.sum() / 1000.0))
            learned = [m for m in LEARNED if m in summary]
            fastest = min(learned, key=lambda m: summary[m]["median"])
            c, b = extra[COMPILED]["median"], summary["lgbm"]["median"]
            findings.append(
                f"LightGBM compiled with lleaves (what `hri run` scores with once its background compile "
                f"is done; the same probabilities bit for bit): median {c:.3f} ms against {b:.3f} ms "
                f"through LightGBM's own predict ({b / max(c, 1e-12):.1f}x faster), "
                f"{c / max(summary[fastest]['median'], 1e-12):.1f}x the fastest learned model "
                f"among the paper's rows ({fastest}). Not judged: the paper timed LightGBM's own "
                "predict (the LightGBM row)."
            )
        return TimingSummary(
            protocol=p, decision_ms=raw.decision_ms, summary=summary, beyond_paper=extra, findings=findings
        )

    def claims(self, summary: TimingSummary) -> list[Claim]:
        return claims(summary.summary)

    def render(self, summary: TimingSummary, out_dir: Path) -> list[Path]:
        """``decision_times.csv``, Fig. 6 and ``section.json`` with the table."""
        from framework.experiments import plots  # heavy (matplotlib): rendering only

        p, times, extra = summary.protocol, summary.decision_ms, summary.beyond_paper
        csv_path = write_csv(
            out_dir / "decision_times.csv",
            ["model", "interaction", "decision_ms"],
            ([m, i, t] for m, ts in times.items() for i, t in enumerate(ts)),
        )
        fig = plots.box_plot(
            {_title(m): ts for m, ts in times.items()},
            out_dir / "fig6_decision_time.png",
            title=f"Time of adaptive_decision over {p.interactions} interactions per model",
            ylabel="decision time (ms, log scale)",
            log=True,
            highlight=[MODEL_TITLES["lgbm"]],
        )
        lines = [
            "| model | median (ms) | mean (ms) | p99 (ms) | max (ms) | IQR (ms) | share beyond whiskers | "
            "total (s) | model file (MB) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for m in times:
            s: ExtraTiming = summary.summary[m] if m in summary.summary else extra[m]
            size = f"{summary.summary[m]['size_mb']:.2f}" if m in summary.summary else "-"
            lines.append(
                f"| {_title(m)} | {s['median']:.3f} | {s['mean']:.3f} | {s['p99']:.3f} | "
                f"{s['maximum']:.3f} | {s['iqr']:.3f} | {s['outlier_share']:.1%} | {s['total_s']:.2f} | "
                f"{size} |"
            )
        section: dict[str, Any] = {
            "protocol": (
                f"{p.interactions} timed decisions per model (MPC H=1, 14 candidate actions scored in one "
                "batched call), models timed one after another in one process; LightGBM predicts with its "
                "own booster, as in the paper"
                + ("; an extra row times the same LightGBM model compiled with lleaves" if extra else "")
            ),
            "summary": summary.summary,
            "beyond_paper": extra,
            "findings": summary.findings,
            "csv": [relative(csv_path, out_dir)],
            "figures": [{"title": "Fig. 6: decision time", "path": relative(fig, out_dir)}],
            "tables": [
                {
                    "title": "Decision time and model size"
                    + (
                        " (LightGBM compiled: the same model compiled with lleaves, beyond the paper)"
                        if extra
                        else ""
                    ),
                    "markdown": "\n".join(lines),
                }
            ],
        }
        return [csv_path, fig, self.write_section(summary, out_dir, section)]


EXPERIMENT = Timing()


def _title(row: str) -> str:
    if row == COMPILED:
        return f"{MODEL_TITLES['lgbm']} compiled"
    return MODEL_TITLES.get(row, row)


def claims(s: dict[str, ModelTiming]) -> list[Claim]:
    """Verdicts for SPEC section 9, row 3 (six sub-claims), from the paper's models' timings."""
    models = list(s)
    out: list[Claim] = []
    by_median = sorted(models, key=lambda m: s[m]["median"])
    learned = [m for m in LEARNED if m in s]
    if "random" in s:
        rank = by_median.index("random") + 1
        out.append(
            Claim(
                id="timing.random_fastest",
                experiment=NAME,
                paper=paper_claim("timing.random_fastest"),
                ours=f"fastest: {by_median[0]} ({s[by_median[0]]['median']:.3f} ms median); Random rank "
                f"{rank} "
                f"({s['random']['median']:.3f} ms)",
                verdict=grade(rank == 1, rank == 2),
                criterion="by median decision time: holds if Random is fastest, partly if second, "
                "otherwise does not hold",
                reason=f"order by median: {' < '.join(by_median)}",
            )
        )
    if "adaboost" in s:
        rank = len(by_median) - by_median.index("adaboost")
        out.append(
            Claim(
                id="timing.adaboost_slowest",
                experiment=NAME,
                paper=paper_claim("timing.adaboost_slowest"),
                ours=f"slowest: {by_median[-1]} ({s[by_median[-1]]['median']:.3f} ms median); AdaBoost "
                f"{s['adaboost']['median']:.3f} ms",
                verdict=grade(rank == 1, rank == 2),
                criterion="by median decision time: holds if AdaBoost is slowest, partly if second slowest, "
                "otherwise does not hold",
                reason=f"AdaBoost is the {rank}. slowest",
            )
        )
    if "lgbm" in s and learned:
        fastest = min(learned, key=lambda m: s[m]["median"])
        ratio = s["lgbm"]["median"] / max(s[fastest]["median"], 1e-12)
        out.append(
            Claim(
                id="timing.lgbm_close_to_fastest",
                experiment=NAME,
                paper=paper_claim("timing.lgbm_close_to_fastest"),
                ours=f"LightGBM median {s['lgbm']['median']:.3f} ms = {ratio:.1f}x the fastest learned model "
                f"({fastest}, {s[fastest]['median']:.3f} ms)",
                verdict=grade(ratio <= CLOSE_FACTOR, ratio <= 2.5 * CLOSE_FACTOR),
                criterion=f"holds if LightGBM's median is within {CLOSE_FACTOR:g}x the fastest learned "
                "model's "
                f"({', '.join(LEARNED)}); partly within {2.5 * CLOSE_FACTOR:g}x; otherwise does not hold",
                reason=f"ratio {ratio:.2f}",
            )
        )
    if {"lgbm", "rf"} <= set(s):
        ratio = s["rf"]["mean"] / max(s["lgbm"]["mean"], 1e-12)
        lo, hi = RF_RATIO_PAPER / RF_RATIO_BAND, RF_RATIO_PAPER * RF_RATIO_BAND
        about = lo <= ratio <= hi
        out.append(
            Claim(
                id="timing.rf_4x_slower",
                experiment=NAME,
                paper=paper_claim("timing.rf_4x_slower"),
                ours=f"mean RF {s['rf']['mean']:.3f} ms / LGBM {s['lgbm']['mean']:.3f} ms = {ratio:.1f}x",
                verdict=grade(about, ratio >= RF_RATIO_PARTIAL),
                criterion=f"ratio of mean decision times RF / LGBM: holds if within a factor "
                f"{RF_RATIO_BAND:g} of {RF_RATIO_PAPER:g} ({lo:.2f} .. {hi:.2f}), partly if RF is slower "
                f"by at least {RF_RATIO_PARTIAL:g}x but outside that band, otherwise does not hold",
                reason=f"ratio {ratio:.2f}"
                + (
                    ""
                    if about or ratio < RF_RATIO_PARTIAL
                    else f": RF is slower, but {'more' if ratio > hi else 'less'} than about 4x"
                ),
            )
        )
        size = s["rf"]["size_mb"] / max(s["lgbm"]["size_mb"], 1e-12)
        out.append(
            Claim(
                id="timing.lgbm_10x_smaller",
                experiment=NAME,
                paper=paper_claim("timing.lgbm_10x_smaller"),
                ours=f"RF {s['rf']['size_mb']:.1f} MB / LGBM {s['lgbm']['size_mb']:.2f} MB = {size:.1f}x",
                verdict=grade(size >= SIZE_FULL, size >= SIZE_PARTIAL),
                criterion=f"size ratio of the saved files RF / LGBM: holds if >= {SIZE_FULL:g}, partly if >= "
                f"{SIZE_PARTIAL:g}, otherwise does not hold (formats: RF as hri-state data, zlib-"
                "compressed, LightGBM as its text model)",
                reason=f"ratio {size:.2f}",
            )
        )
    if {"dt", "lgbm"} <= set(s):
        lower_std = s["dt"]["std"] < s["lgbm"]["std"]
        fewer_out = s["dt"]["outlier_share"] <= s["lgbm"]["outlier_share"]
        out.append(
            Claim(
                id="timing.dt_low_variance",
                experiment=NAME,
                paper=paper_claim("timing.dt_low_variance"),
                ours=f"std DT {s['dt']['std']:.3f} ms vs LGBM {s['lgbm']['std']:.3f} ms; beyond whiskers DT "
                f"{s['dt']['outlier_share']:.1%} vs LGBM {s['lgbm']['outlier_share']:.1%}",
                verdict=grade(lower_std and fewer_out, lower_std or fewer_out),
                criterion="holds if DT has both a smaller standard deviation and a smaller-or-equal "
                "share of points "
                "beyond the box-plot whiskers than LightGBM; partly if one of the two; otherwise does "
                "not hold",
                reason=f"smaller std: {lower_std}; fewer outliers: {fewer_out}",
            )
        )
    if "knn" in s and len(learned) >= 2:
        tail = {m: s[m]["p99"] / max(s[m]["median"], 1e-12) for m in learned}
        order = sorted(learned, key=lambda m: -tail[m])
        rank = order.index("knn") + 1
        out.append(
            Claim(
                id="timing.knn_unstable",
                experiment=NAME,
                paper=paper_claim("timing.knn_unstable"),
                ours="p99 / median: " + ", ".join(f"{m} {tail[m]:.1f}" for m in order),
                verdict=grade(rank == 1, rank <= (len(order) + 1) // 2),
                criterion="tail ratio p99 / median among the learned models: holds if KNN's is the "
                "largest, partly if "
                "in the upper half, otherwise does not hold",
                reason=f"KNN rank {rank} of {len(order)}",
            )
        )
    return out

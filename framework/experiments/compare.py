"""Tables 2-5 of the paper: every user model with and without outlier removal, held-out F1.

Protocol: the base dataset (``Protocol.sims`` simulations of the random exploration policy),
the 25% held-out split of :func:`framework.learning.training.split_dataset` (grouped by simulation,
stratified), every model of ``Protocol.models`` trained with each of ``Protocol.outliers``
(``none`` = Table 2, Isolation Forest / LOF / One-class SVM = Tables 3-5): accuracy, macro F1,
F1 per class, training time, size of the saved model file.

Uncertainty: differences of macro F1 between two models on the same held-out rows get a paired
cluster-bootstrap 95% CI (resampling whole held-out simulations, 1000 resamples), because the
12 rounds of one talk are correlated.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NotRequired, TypedDict

import numpy as np

from framework.experiments.claims import FAILS, HOLDS, PARTLY, Claim, grade, paper_claim
from framework.experiments.common import (
    MODEL_TITLES,
    OUTLIER_TITLES,
    Protocol,
    TrainedModel,
    base_dataset,
    decode_labels,
    encode_digits,
    test_truth,
    trained_models,
)
from framework.experiments.experiment import Experiment, RawResults, SectionSummary
from framework.experiments.output import relative, write_csv
from framework.experiments.runner import Runner
from framework.experiments.stats import Interval, IntervalDict, bootstrap_statistic_ci, macro_f1
from framework.interaction.features import LABELS
from framework.learning.dataset import read_dataset

NAME = "compare"
#: A macro-F1 gain from outlier removal at most this large counts as "minimal".
MINIMAL_GAIN = 0.01
#: ... and a significant gain above this is clearly more than minimal.
CLEAR_GAIN = 0.03
N_BOOT = 1000


def f1_difference(
    y: np.ndarray, groups: np.ndarray, pred_a: np.ndarray, pred_b: np.ndarray, seed: int
) -> Interval:
    """Macro F1 of ``a`` minus that of ``b`` on the same rows, with a paired cluster-bootstrap CI."""
    k = len(LABELS)

    def stat(idx: np.ndarray) -> float:
        return macro_f1(y[idx], pred_a[idx], k) - macro_f1(y[idx], pred_b[idx], k)

    return bootstrap_statistic_ci(stat, len(y), groups=groups, n_boot=N_BOOT, seed=seed)


@dataclass(frozen=True)
class CompareRaw(RawResults):
    """Every trained model, and the held-out rows they were scored on."""

    #: :func:`~framework.experiments.common.train_unit` per ``"<model>-<outliers>"``
    trained: dict[str, TrainedModel]
    #: true label of every held-out row (digits, as the models' predictions)
    truth: str
    #: the simulation of every held-out row (the bootstrap resamples whole simulations)
    groups: list[Any]
    #: rows per label in the base dataset
    label_counts: dict[str, int]


class ModelRow(TypedDict):
    """One row of Tables 2-5 (and of ``models.csv``, in this column order)."""

    model: str
    outliers: str
    accuracy: float
    macro_f1: float
    f1_bad: float
    f1_neutral: float
    f1_good: float
    train_s: float
    size_mb: float
    train_rows: int
    removed: int


class Lead(IntervalDict):
    """The best model's lead in macro F1 over the second, with its CI."""

    best: str
    second: str


class Analysis(TypedDict):
    #: models trained on all rows, best macro F1 first
    ranking: list[str]
    lead: NotRequired[Lead]
    #: LightGBM's macro F1 after each outlier removal minus without
    lgbm_outlier_gain: NotRequired[dict[str, IntervalDict]]


@dataclass(frozen=True)
class CompareSummary(SectionSummary):
    rows: list[ModelRow]
    analysis: Analysis
    label_counts: dict[str, int]


class Compare(Experiment[CompareRaw, CompareSummary]):
    name = NAME
    title = "Model comparison (paper Tables 2-5)"
    raw_type = CompareRaw

    def compute(self, protocol: Protocol, runner: Runner) -> CompareRaw:
        """Train everything (cached per model and outlier method)."""
        p = protocol
        trained = trained_models(runner, p, p.models, p.outliers, label="compare: models x outlier removal")
        y, groups = test_truth(runner, p)
        label_counts = read_dataset(base_dataset(runner, p)).label_counts()
        return CompareRaw(
            protocol=p,
            trained=trained,
            truth=encode_digits(y),
            groups=groups.tolist(),
            label_counts=label_counts,
        )

    def summarise(self, raw: CompareRaw) -> CompareSummary:
        p = raw.protocol
        rows: list[ModelRow] = []
        for o in p.outliers:
            for m in p.models:
                r = raw.trained[f"{m}-{o}"]
                mt = r["metrics"]
                rows.append(
                    ModelRow(
                        model=m,
                        outliers=o,
                        accuracy=mt["accuracy"],
                        macro_f1=mt["macro_f1"],
                        f1_bad=mt["f1"]["bad"],
                        f1_neutral=mt["f1"]["neutral"],
                        f1_good=mt["f1"]["good"],
                        train_s=r["train_seconds"],
                        size_mb=r["size_bytes"] / 1e6,
                        train_rows=r["train_rows"],
                        removed=r["removed"],
                    )
                )
        y, groups = decode_labels(raw.truth), np.asarray(raw.groups)
        preds = {k: decode_labels(v["predictions"]) for k, v in raw.trained.items()}
        # rank the models trained on all rows; bootstrap the lead of the best over the second
        base = sorted((r for r in rows if r["outliers"] == "none"), key=lambda r: -r["macro_f1"])
        analysis = Analysis(ranking=[r["model"] for r in base])
        if len(base) >= 2:
            a, b = base[0]["model"], base[1]["model"]
            analysis["lead"] = Lead(
                best=a,
                second=b,
                **f1_difference(y, groups, preds[f"{a}-none"], preds[f"{b}-none"], p.seed).to_dict(),
            )
        if "lgbm" in p.models:
            analysis["lgbm_outlier_gain"] = {
                o: f1_difference(y, groups, preds[f"lgbm-{o}"], preds["lgbm-none"], p.seed + 1).to_dict()
                for o in p.outliers
                if o != "none"
            }
        return CompareSummary(protocol=p, rows=rows, analysis=analysis, label_counts=dict(raw.label_counts))

    def claims(self, summary: CompareSummary) -> list[Claim]:
        return claims(summary)

    def render(self, summary: CompareSummary, out_dir: Path) -> list[Path]:
        """``models.csv``, the bar chart and ``section.json`` with Tables 2-5."""
        from framework.experiments import plots  # heavy (matplotlib): rendering only

        p, rows = summary.protocol, summary.rows
        csv_path = write_csv(out_dir / "models.csv", list(rows[0]), [list(r.values()) for r in rows])
        f1 = {(r["model"], r["outliers"]): r["macro_f1"] for r in rows}
        fig = plots.grouped_bars(
            {MODEL_TITLES.get(m, m): {OUTLIER_TITLES[o]: f1[(m, o)] for o in p.outliers} for m in p.models},
            out_dir / "macro_f1.png",
            title="Held-out macro F1 per model and outlier removal",
            ylabel="macro F1 (25% held-out split)",
        )
        tables = []
        for i, o in enumerate(p.outliers):
            sub = [r for r in rows if r["outliers"] == o]
            title = (
                f"Table {i + 2}: outlier removal {OUTLIER_TITLES[o]}"
                if o != "none"
                else "Table 2: no outlier removal"
            )
            tables.append({"title": title, "markdown": _markdown(sub)})
        section = {
            "protocol": (
                f"{p.sims} simulated experiments ({p.sims * p.rounds} samples) of the random exploration "
                f"policy, persona {p.persona}; 25% held out (grouped by simulation, stratified, seed "
                f"{p.seed}); models {', '.join(p.models)}; outlier removal {', '.join(p.outliers)}"
                + (f"; hyper-parameter overrides {dict(p.model_params)}" if p.model_params else "")
            ),
            "tables": tables,
            "csv": [relative(csv_path, out_dir)],
            "figures": [{"title": "Macro F1 per model and outlier removal", "path": relative(fig, out_dir)}],
            "rows": rows,
            "analysis": summary.analysis,
            "label_counts": summary.label_counts,
        }
        return [csv_path, fig, self.write_section(summary, out_dir, section)]


EXPERIMENT = Compare()


def _markdown(rows: list[ModelRow]) -> str:
    head = (
        "| model | accuracy | macro F1 | F1 bad | F1 neutral | F1 good | training (s) | model file (MB) "
        "| rows removed |\n|---|---|---|---|---|---|---|---|---|\n"
    )
    best = max(r["macro_f1"] for r in rows)
    lines = []
    for r in rows:
        f1 = f"**{r['macro_f1']:.3f}**" if r["macro_f1"] == best else f"{r['macro_f1']:.3f}"
        lines.append(
            f"| {MODEL_TITLES.get(r['model'], r['model'])} | {r['accuracy']:.3f} | {f1} | "
            f"{r['f1_bad']:.3f} | {r['f1_neutral']:.3f} | {r['f1_good']:.3f} | {r['train_s']:.2f} | "
            f"{r['size_mb']:.2f} | {r['removed']} |"
        )
    return head + "\n".join(lines)


def claims(summary: CompareSummary) -> list[Claim]:
    """Verdicts for SPEC section 9, row 1 (criteria in each claim's ``criterion``)."""
    an = summary.analysis
    ranking: list[str] = an["ranking"]
    f1 = {r["model"]: r["macro_f1"] for r in summary.rows if r["outliers"] == "none"}
    out: list[Claim] = []
    lead = an.get("lead")
    if "lgbm" in ranking and lead:
        best_is_lgbm = ranking[0] == "lgbm"
        beyond = lead["low"] > 0
        if best_is_lgbm:
            verdict = grade(beyond, True)
            reason = (
                f"LightGBM has the highest macro F1 ({f1['lgbm']:.3f}); its lead over {lead['second']} "
                f"is {lead['estimate']:+.3f} (95% CI {lead['low']:+.3f} .. {lead['high']:+.3f}), "
                + ("beyond the CI" if beyond else "within the CI (not a clear lead)")
            )
        else:
            within = ranking[1] == "lgbm" and lead["low"] <= 0
            verdict = PARTLY if within else FAILS
            reason = (
                f"{ranking[0]} is best ({f1[ranking[0]]:.3f}); LightGBM ranks "
                f"{ranking.index('lgbm') + 1} ({f1['lgbm']:.3f})"
                + ("; the leader's margin is within the bootstrap CI" if within else "")
            )
        out.append(
            Claim(
                id="compare.lgbm_best",
                experiment=NAME,
                paper=paper_claim("compare.lgbm_best"),
                ours=f"best: {ranking[0]} ({f1[ranking[0]]:.3f}); ranking {' > '.join(ranking)}",
                verdict=verdict,
                criterion="holds if LightGBM has the highest held-out macro F1 and the paired "
                "cluster-bootstrap 95% "
                "CI of its lead over the second excludes 0; partly if it is highest but the lead is within "
                "the CI, or second with the leader's margin within the CI; otherwise does not hold",
                reason=reason,
            )
        )
    if {"rf", "dt"} <= set(ranking):
        r_rf, r_dt = ranking.index("rf") + 1, ranking.index("dt") + 1
        full = r_rf == 2 and r_dt == 3
        partial = r_rf <= 3 and r_dt <= 3 or r_rf == 2
        out.append(
            Claim(
                id="compare.rf_second_dt_third",
                experiment=NAME,
                paper=paper_claim("compare.rf_second_dt_third"),
                ours=f"Random Forest rank {r_rf} ({f1['rf']:.3f}), Decision Tree rank {r_dt} "
                f"({f1['dt']:.3f})",
                verdict=grade(full, partial),
                criterion="ranks by held-out macro F1 without outlier removal: holds if RF is 2nd and DT "
                "3rd; partly "
                "if both are in the top 3 (either order) or RF is 2nd; otherwise does not hold",
                reason=f"ranking {' > '.join(ranking)}",
            )
        )
    gains = an.get("lgbm_outlier_gain") or {}
    if gains:
        sig = {o: g for o, g in gains.items() if g["low"] > 0}
        big = {o: g for o, g in sig.items() if g["estimate"] > CLEAR_GAIN}
        material = {o: g for o, g in sig.items() if g["estimate"] > MINIMAL_GAIN}
        verdict = FAILS if big else PARTLY if material else HOLDS
        desc = "; ".join(
            f"{OUTLIER_TITLES[o]} {g['estimate']:+.3f} (CI {g['low']:+.3f} .. {g['high']:+.3f})"
            for o, g in gains.items()
        )
        out.append(
            Claim(
                id="compare.outliers_minimal_for_lgbm",
                experiment=NAME,
                paper=paper_claim("compare.outliers_minimal_for_lgbm"),
                ours=f"LightGBM macro-F1 change vs. no removal: {desc}",
                verdict=verdict,
                criterion=f"a gain is significant if its paired bootstrap 95% CI is above 0; holds if no "
                "method gives a "
                f"significant gain above {MINIMAL_GAIN}; partly if significant gains exist but none above "
                f"{CLEAR_GAIN}; does not hold if any significant gain exceeds {CLEAR_GAIN}",
                reason=(
                    "no significant gain above the threshold"
                    if verdict == HOLDS
                    else f"significant gain(s): {', '.join(sorted(material or big))}"
                ),
            )
        )
    return out

"""Fig. 5 of the paper: the reward the MPC module earns with each user model.

Protocol: for each model (trained on the 75% split of the base dataset without outlier
removal), ``Protocol.experiments`` simulated experiments of ``Protocol.rounds`` rounds; in every
round the MPC decision module (:class:`framework.decision.mpc.MPCDecision`, horizon 1 = the paper's greedy
choice) picks the robot's action through the same ``decide`` a live run uses
(:func:`framework.decision.module.decide_now`), the simulated user reacts
(:func:`simulator.batch.talk.simulate_talk`), and Eq. 1 scores the change. The figure is the sum
of Eq. 1 over the rounds of one experiment. Experiment ``i`` meets the same simulated person and
robot gaze strategy for every model (:func:`~framework.experiments.common.experiment_seed`), so
the comparison is paired by design; the tests below treat the groups as independent anyway
(Kruskal-Wallis, then Holm-corrected pairwise Mann-Whitney U with Cliff's delta), which is the
conservative choice.

The paper also evaluates the models trained on cleaned data (outlier removal): the models of
``Protocol.clean_models`` (LightGBM and Random Forest) run the same experiments after each
outlier method, and each cleaned variant is compared with its uncleaned model on the same
people (paired bootstrap CI and Holm-corrected Wilcoxon signed-rank test).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np

from framework.decision.module import Decision, DecisionContext, decide_now
from framework.experiments.claims import FAILS, PARTLY, Claim, grade, paper_claim
from framework.experiments.common import (
    MODEL_TITLES,
    Protocol,
    base_dataset,
    chunks,
    experiment_seed,
    model_file,
)
from framework.experiments.experiment import Experiment, RawResults, SectionSummary
from framework.experiments.output import relative, write_csv
from framework.experiments.runner import Runner, Unit
from framework.experiments.stats import (
    IntervalDict,
    KruskalResult,
    PairwiseResult,
    SampleStats,
    bootstrap_mean_ci,
    describe,
    find_pair,
    holm,
    kruskal_wallis,
    pairwise_mannwhitney,
    wilcoxon_pvalue,
)
from framework.learning.dataset import read_dataset
from framework.learning.transition_model import TransitionModel
from simulator.batch.talk import simulate_talk

if TYPE_CHECKING:
    from framework.decision.mpc import MPCDecision
    from framework.learning.user_models import UserModel

NAME = "evaluate"
ALPHA = 0.05
CHUNK = 25


class Talks(TypedDict):
    """What :func:`run_talks` returns for a range of experiments (and :func:`merge` for all)."""

    #: sum of Eq. 1 per experiment, in experiment order
    rewards: list[float]
    #: wall time of every decision (ms)
    decision_ms: list[float]
    #: how often each label and each action occurred
    labels: dict[str, int]
    actions: dict[str, int]


def make_mpc(model: UserModel, horizon: int, seed: int, **options: Any) -> MPCDecision:
    """An MPC decision module over a fitted user model, prepared (what its ``setup`` does)."""
    from framework.decision.mpc import MPCDecision  # heavy: sklearn, lightgbm

    mpc = MPCDecision(model=model, horizon=horizon, seed=seed, **options)
    mpc.prepare()
    return mpc


def run_talks(
    model_path: str,
    start: int,
    stop: int,
    seed: int,
    persona: str,
    rounds: int,
    horizon: int = 1,
    dataset: str | None = None,
    compiled: str = "never",
) -> dict[str, Any]:
    """Experiments ``start..stop-1`` with the MPC module over the model in ``model_path``.

    Returns per experiment the sum of Eq. 1, the decision times (ms, wall clock around
    ``decide``), and overall label and action counts. Horizons above 1 need the base
    ``dataset`` (the MPC module fits its transition model on it, once per unit). ``compiled``
    is the MPC module's option (``"never"``: LightGBM predicts with its own booster, as in the
    paper, whatever compiled models the user's data directory holds; results are the same).
    """
    from framework.learning.user_models import load_model  # heavy: sklearn, lightgbm
    from simulator.user.persona_user import create_user  # heavy: durable_rules

    model = load_model(model_path).model
    options: dict[str, Any] = {}
    if horizon > 1:
        if dataset is None:
            raise ValueError("horizon > 1 needs the base dataset")
        options["transition"] = TransitionModel().fit(read_dataset(dataset))
        options["objective"] = "labels"  # the label objective's beam (the horizon study has both)
    rewards: list[float] = []
    times: list[float] = []
    labels: Counter[str] = Counter()
    actions: Counter[str] = Counter()
    for i in range(start, stop):
        user_seed, strategy = experiment_seed(seed, i)
        mpc = make_mpc(model, horizon, seed + i, compiled=compiled, **options)
        user = create_user(persona, None, user_seed)

        def policy(ctx: DecisionContext, _mpc: MPCDecision = mpc) -> Decision:
            t0 = time.perf_counter()
            d = decide_now(_mpc, ctx)
            times.append((time.perf_counter() - t0) * 1000.0)
            return d

        samples = simulate_talk(user, policy, rounds=rounds, gaze_strategy=strategy, talk=0)
        rewards.append(float(sum(s.reward for s in samples)))
        labels.update(s.label for s in samples)
        actions.update(s.action for s in samples)
    return {"rewards": rewards, "decision_ms": times, "labels": dict(labels), "actions": dict(actions)}


def talk_units(
    runner: Runner,
    p: Protocol,
    models: tuple[str, ...],
    experiments: int,
    horizon: int,
    prefix: str = "",
    outliers: str = "none",
) -> list[Unit]:
    dataset = str(base_dataset(runner, p)) if horizon > 1 else None
    units = []
    for m in models:
        path = model_file(runner, p, m, outliers)
        for a, b in chunks(experiments, CHUNK):
            units.append(
                Unit(
                    f"{prefix}{m}-h{horizon}-{a:05d}-{b:05d}",
                    run_talks,
                    {
                        "model_path": str(path),
                        "start": a,
                        "stop": b,
                        "seed": p.seed,
                        "persona": p.persona,
                        "rounds": p.rounds,
                        "horizon": horizon,
                        "dataset": dataset,
                    },
                )
            )
    return units


def merge(results: dict[str, dict[str, Any]], keys: list[str]) -> Talks:
    rewards: list[float] = []
    times: list[float] = []
    labels: Counter[str] = Counter()
    actions: Counter[str] = Counter()
    for k in keys:
        r = results[k]
        rewards += r["rewards"]
        times += r["decision_ms"]
        labels.update(r["labels"])
        actions.update(r["actions"])
    return Talks(rewards=rewards, decision_ms=times, labels=dict(labels), actions=dict(actions))


def part_params(p: Protocol) -> dict[str, Any]:
    return {
        "experiments": p.experiments,
        "rounds": p.rounds,
        "seed": p.seed,
        "persona": p.persona,
        "sims": p.sims,
        "model_params": {k: dict(v) for k, v in sorted(p.model_params.items())},
        "horizon": 1,
    }


def per_model_results(runner: Runner, p: Protocol, models: tuple[str, ...]) -> dict[str, Talks]:
    """The evaluation's talks of ``models`` (cached units are shared with ``hri experiment evaluate``)."""
    units = talk_units(runner, p, models, p.experiments, 1)
    results = runner.run(NAME, part_params(p), units, label="evaluate: MPC talks per model")
    return {m: merge(results, [u.key for u in units if u.key.startswith(f"{m}-h1-")]) for m in models}


def cleaned_results(runner: Runner, p: Protocol) -> dict[str, Talks]:
    """The evaluation's talks of the cleaned variants, keyed ``"<model>-<outliers>"``."""
    variants = [o for o in p.outliers if o != "none"]
    models = tuple(m for m in p.clean_models if m in p.models)
    units: list[Unit] = []
    for o in variants:
        units += talk_units(runner, p, models, p.experiments, 1, prefix=f"clean-{o}-", outliers=o)
    if not units:
        return {}
    results = runner.run(NAME, part_params(p), units, label="evaluate: cleaned models")
    return {
        f"{m}-{o}": merge(results, [u.key for u in units if u.key.startswith(f"clean-{o}-{m}-h1-")])
        for o in variants
        for m in models
    }


def model_rewards(runner: Runner, p: Protocol, models: tuple[str, ...]) -> dict[str, list[float]]:
    """Reward per evaluation experiment of each model (in experiment order)."""
    return {m: r["rewards"] for m, r in per_model_results(runner, p, models).items()}


@dataclass(frozen=True)
class EvaluateRaw(RawResults):
    #: the talks of every model trained without outlier removal
    talks: dict[str, Talks]
    #: the talks of the cleaned variants, ``"<model>-<outliers>"``
    cleaned: dict[str, Talks]


class RewardStats(SampleStats):
    """The reward per experiment of one model: descriptive statistics and the mean's 95% CI."""

    ci: IntervalDict


class CleanedComparison(TypedDict):
    """A cleaned variant against its model trained on all rows, on the same people."""

    model: str
    outliers: str
    rewards: list[float]
    mean: float
    #: mean paired difference (cleaned minus uncleaned), its CI, the Wilcoxon p-value, Holm-corrected
    diff: float
    ci: IntervalDict
    p: float
    p_holm: float


@dataclass(frozen=True)
class EvaluateSummary(SectionSummary):
    #: reward per experiment of each model, in experiment order
    rewards: dict[str, list[float]]
    summary: dict[str, RewardStats]
    #: models by mean reward, best first
    ranking: list[str]
    kruskal: KruskalResult
    pairs: list[PairwiseResult]
    labels: dict[str, dict[str, int]]
    actions: dict[str, dict[str, int]]
    cleaned: dict[str, CleanedComparison]


class Evaluate(Experiment[EvaluateRaw, EvaluateSummary]):
    name = NAME
    title = "Evaluation with the MPC module (paper Fig. 5)"
    raw_type = EvaluateRaw

    def compute(self, protocol: Protocol, runner: Runner) -> EvaluateRaw:
        talks = per_model_results(runner, protocol, protocol.models)
        return EvaluateRaw(protocol=protocol, talks=talks, cleaned=cleaned_results(runner, protocol))

    def summarise(self, raw: EvaluateRaw) -> EvaluateSummary:
        p = raw.protocol
        groups = {m: np.asarray(raw.talks[m]["rewards"]) for m in p.models}
        summary = {
            m: RewardStats(**describe(g), ci=bootstrap_mean_ci(g, seed=p.seed).to_dict())
            for m, g in groups.items()
        }
        return EvaluateSummary(
            protocol=p,
            rewards={m: raw.talks[m]["rewards"] for m in p.models},
            summary=summary,
            ranking=sorted(p.models, key=lambda m: -summary[m]["mean"]),
            kruskal=kruskal_wallis(groups),
            pairs=pairwise_mannwhitney(groups, alpha=ALPHA),
            labels={m: raw.talks[m]["labels"] for m in p.models},
            actions={m: raw.talks[m]["actions"] for m in p.models},
            cleaned=_cleaned_comparisons(p, raw.cleaned, groups),
        )

    def claims(self, summary: EvaluateSummary) -> list[Claim]:
        return claims(summary)

    def render(self, summary: EvaluateSummary, out_dir: Path) -> list[Path]:
        """``rewards.csv``, Fig. 5 (and the cleaned models' box plots), ``section.json``."""
        from framework.experiments import plots  # heavy (matplotlib): rendering only

        p, cleaned = summary.protocol, summary.cleaned
        rows: list[list[Any]] = [[m, i, r] for m in p.models for i, r in enumerate(summary.rewards[m])]
        rows += [[key, i, r] for key, c in cleaned.items() for i, r in enumerate(c["rewards"])]
        csv_path = write_csv(out_dir / "rewards.csv", ["model", "experiment", "reward_sum"], rows)
        fig = plots.box_plot(
            {MODEL_TITLES.get(m, m): summary.rewards[m] for m in p.models},
            out_dir / "fig5_rewards.png",
            title=f"Sum of Eq. 1 per simulated experiment ({p.experiments} x {p.rounds} rounds, MPC H=1)",
            ylabel="reward per experiment",
            highlight=[MODEL_TITLES["lgbm"], MODEL_TITLES["rf"]],
        )
        files = [csv_path, fig]
        section: dict[str, Any] = {
            "protocol": (
                f"{p.experiments} simulated experiments x {p.rounds} rounds per model, persona {p.persona}, "
                "MPC with prediction/control horizon 1, models trained without outlier removal; the same "
                "simulated people and gaze strategies for every model"
            ),
            "summary": summary.summary,
            "ranking": summary.ranking,
            "kruskal": summary.kruskal.__dict__,
            "pairs": [r.to_dict() for r in summary.pairs],
            "labels": summary.labels,
            "actions": summary.actions,
            "csv": [relative(csv_path, out_dir)],
            "figures": [{"title": "Fig. 5: reward per experiment", "path": relative(fig, out_dir)}],
            "tables": [
                {
                    "title": "Reward per experiment (sum of Eq. 1 over the rounds)",
                    "markdown": _table(p, summary.summary),
                },
                {
                    "title": "Pairwise Mann-Whitney U (two-sided, Holm-corrected)",
                    "markdown": _pairs_table(summary.pairs),
                },
            ],
            "cleaned": cleaned,
        }
        if cleaned:
            section["tables"].append(
                {
                    "title": (
                        "Models trained on cleaned data vs. without outlier removal (paired, same people)"
                    ),
                    "markdown": _cleaned_table(cleaned),
                }
            )
            boxes = {
                f"{MODEL_TITLES.get(m, m)} none": summary.rewards[m]
                for m in p.clean_models
                if m in summary.rewards
            }
            boxes.update(
                {
                    f"{MODEL_TITLES.get(c['model'], c['model'])} {c['outliers']}": c["rewards"]
                    for c in cleaned.values()
                }
            )
            cfig = plots.box_plot(
                boxes,
                out_dir / "fig5_cleaned.png",
                title=f"Fig. 5 with the models trained on cleaned data ({p.experiments} x {p.rounds} rounds)",
                ylabel="reward per experiment",
            )
            section["figures"].append({"title": "Fig. 5: cleaned models", "path": relative(cfig, out_dir)})
            files.append(cfig)
        return [*files, self.write_section(summary, out_dir, section)]


EXPERIMENT = Evaluate()


def _cleaned_comparisons(
    p: Protocol, cleaned: dict[str, Talks], groups: dict[str, np.ndarray]
) -> dict[str, CleanedComparison]:
    """Per cleaned variant: its rewards and the paired comparison with the uncleaned model."""
    out: dict[str, CleanedComparison] = {}
    for i, (key, r) in enumerate(cleaned.items()):
        m, o = key.split("-", 1)
        x, ref = np.asarray(r["rewards"]), groups[m]
        d = x - ref
        out[key] = CleanedComparison(
            model=m,
            outliers=o,
            rewards=r["rewards"],
            mean=float(x.mean()),
            diff=float(d.mean()),
            ci=bootstrap_mean_ci(d, seed=p.seed + 31 + i).to_dict(),
            p=wilcoxon_pvalue(x, ref),
            p_holm=float("nan"),
        )
    for c, ph in zip(out.values(), holm([c["p"] for c in out.values()]), strict=True):
        c["p_holm"] = float(ph)
    return out


def _cleaned_table(cleaned: dict[str, CleanedComparison]) -> str:
    lines = [
        "| model | outlier removal | mean reward | minus no removal (95% CI) | Wilcoxon p (Holm) |",
        "|---|---|---|---|---|",
    ]
    for c in cleaned.values():
        lines.append(
            f"| {MODEL_TITLES.get(c['model'], c['model'])} | {c['outliers']} | {c['mean']:.3f} | "
            f"{c['diff']:+.3f} ({c['ci']['low']:+.3f} .. {c['ci']['high']:+.3f}) | {c['p_holm']:.3g} |"
        )
    return "\n".join(lines)


def _table(p: Protocol, summary: dict[str, RewardStats]) -> str:
    lines = ["| model | mean (95% CI) | median | Q1 | Q3 | n |", "|---|---|---|---|---|---|"]
    for m in p.models:
        s = summary[m]
        lines.append(
            f"| {MODEL_TITLES.get(m, m)} | {s['mean']:.3f} ({s['ci']['low']:.3f} .. {s['ci']['high']:.3f}) "
            f"| {s['median']:.3f} | {s['q1']:.3f} | {s['q3']:.3f} | {s['n']} |"
        )
    return "\n".join(lines)


def _pairs_table(pairs: list[PairwiseResult]) -> str:
    lines = [
        "| a | b | U | p | p (Holm) | Cliff's delta | effect | significant |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in pairs:
        lines.append(
            f"| {r.a} | {r.b} | {r.u:.0f} | {r.pvalue:.3g} | {r.p_holm:.3g} | {r.cliffs_delta:+.3f} | "
            f"{r.magnitude} | {'yes' if r.significant else 'no'} |"
        )
    return "\n".join(lines)


def claims(s: EvaluateSummary) -> list[Claim]:
    """Verdicts for SPEC section 9, row 2."""
    out: list[Claim] = []
    ranking, summary = s.ranking, s.summary
    if not {"lgbm", "rf"} <= set(ranking):
        return out + _cleaned_claims(s.cleaned)
    top2 = set(ranking[:2])
    full = ranking[:2] == ["lgbm", "rf"]
    partial = top2 == {"lgbm", "rf"} or ranking[0] == "lgbm"
    out.append(
        Claim(
            id="evaluate.lgbm_best_rf_second",
            experiment=NAME,
            paper=paper_claim("evaluate.lgbm_best_rf_second"),
            ours="ranking by mean reward: " + " > ".join(f"{m} {summary[m]['mean']:.2f}" for m in ranking),
            verdict=grade(full, partial),
            criterion="rank by mean reward per experiment: holds if LightGBM is 1st and RF 2nd; partly "
            "if they are "
            "the top two in the other order or LightGBM is 1st; otherwise does not hold",
            reason=f"top two: {ranking[0]}, {ranking[1]}",
        )
    )
    pairs = s.pairs
    others = [m for m in ranking if m not in ("lgbm", "rf")]
    checks: list[tuple[str, str, bool]] = []
    for leader in ("lgbm", "rf"):
        for o in others:
            r, sign = find_pair(pairs, leader, o)
            better = sign * r.cliffs_delta > 0
            checks.append((leader, o, bool(r.significant and better)))
    n_ok = sum(ok for _, _, ok in checks)
    kw_ok = s.kruskal.pvalue < ALPHA
    failed = [f"{a}>{b}" for a, b, ok in checks if not ok]
    verdict = grade(kw_ok and n_ok == len(checks), n_ok * 2 >= len(checks)) if checks else FAILS
    if not checks:
        verdict = PARTLY if kw_ok else FAILS
    out.append(
        Claim(
            id="evaluate.lead_significant",
            experiment=NAME,
            paper=paper_claim("evaluate.lead_significant"),
            ours=(
                f"Kruskal-Wallis H={s.kruskal.statistic:.1f}, "
                f"p={s.kruskal.pvalue:.3g}; "
                f"{n_ok} of {len(checks)} pairs (LGBM or RF vs. each other model) significantly better"
            ),
            verdict=verdict,
            criterion=f"holds if Kruskal-Wallis p < {ALPHA} and every pair (LGBM vs. X, RF vs. X, X "
            "among the other "
            f"models) has Holm-adjusted Mann-Whitney p < {ALPHA} with Cliff's delta in favour of LGBM/RF; "
            "partly if at least half of these pairs are; otherwise does not hold",
            reason="all pairs significant"
            if not failed
            else f"not significantly better: {', '.join(failed)}",
        )
    )
    return out + _cleaned_claims(s.cleaned)


def _cleaned_claims(cleaned: dict[str, CleanedComparison]) -> list[Claim]:
    """The verdict on the cleaned models of Fig. 5 (none if they were not evaluated)."""
    out: list[Claim] = []
    if cleaned:
        sig = [k for k, c in cleaned.items() if c["p_holm"] < ALPHA]
        better = [
            c["diff"] for c in cleaned.values() if c["model"] == "lgbm" and c["outliers"] in ("if", "lof")
        ]
        mean_better = float(np.mean(better)) if better else float("nan")
        slightly_better = bool(better) and mean_better >= 0.0
        out.append(
            Claim(
                id="evaluate.cleaned_not_significant",
                experiment=NAME,
                paper=paper_claim("evaluate.cleaned_not_significant"),
                ours="; ".join(
                    f"{c['model']} {c['outliers']} {c['diff']:+.3f} (CI {c['ci']['low']:+.3f} .. "
                    f"{c['ci']['high']:+.3f}, Holm p={c['p_holm']:.2g})"
                    for c in cleaned.values()
                ),
                verdict=grade(not sig and slightly_better, not sig or slightly_better),
                criterion=f"cleaned minus uncleaned reward per experiment on the same people: holds if no "
                f"variant differs significantly (Holm-corrected Wilcoxon p >= {ALPHA}) and LightGBM's IF and "
                "LOF variants are on average at least as good (slightly better); partly if only one of the "
                "two; otherwise does not hold",
                reason=(f"significant: {', '.join(sig)}" if sig else "no significant difference")
                + f"; LightGBM IF/LOF mean difference {mean_better:+.3f}",
            )
        )
    return out

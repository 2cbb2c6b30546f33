"""Fig. 7 of the paper: personalisation over many talks with one simulated individual.

Protocol: ``Protocol.repetitions`` repetitions; repetition ``r`` is one simulated individual
(``create_user(persona, individual=...)``: a person sampled around the persona, with personal
preferences that differ from the base population the model was trained on) who has
``Protocol.talks`` talks of ``Protocol.rounds`` rounds with the robot. The MPC module (H=1)
starts from the base model (trained without outlier removal) and, after every talk, adapts
through :class:`framework.learning.adaptation.Adapter`:

* ``retrain`` (the paper's): a fresh model on all of this person's samples (weight 1) plus
  ``Protocol.base_samples`` rows bootstrapped from the base dataset (weight 0.05), and the
  plain greedy MPC on it (no exploration) - the Fig. 7 reproduction, judged by the claims;
* ``ensemble`` (the paper's variant that "did worse"): one new model per talk, soft voting,
  greedy;
* ``explore`` (beyond the paper, an extra row): ``retrain`` with the adaptation module's
  optimistic exploration (``exploration`` 0.5, :mod:`framework.learning.adaptation`), which lets the
  MPC try actions the base population dislikes; LightGBM only by default
  (``EXPLORE_MODELS``: a Random Forest row costs another ~40 minutes of retraining here);
* ``none``: the base model throughout (the reference).

For each (model, variant) the figure is the mean reward per decision of each talk, averaged
over repetitions, with a bootstrap 95% band across repetitions; the plateau is the knee of a
broken-stick fit of that mean curve with a bootstrap CI over the individuals
(:func:`framework.experiments.stats.knee`); the band rule
(:func:`framework.experiments.stats.plateau`) is reported beside it. Each repetition meets the same
individual and gaze strategies in every variant, so differences are paired.

Cost: the ensemble's prediction time grows with one member per talk, so by default only
LightGBM runs the ensemble variant (``ENSEMBLE_MODELS``); a Random Forest ensemble of 50 x 500
trees would need minutes per talk on this machine.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from framework.core.events import GAZE_STRATEGIES
from framework.decision.module import DecisionContext, Feedback, decide_now
from framework.experiments.claims import Claim, grade, paper_claim
from framework.experiments.common import MODEL_TITLES, Protocol, base_dataset, model_file
from framework.experiments.evaluate import make_mpc
from framework.experiments.experiment import Experiment, RawResults, SectionSummary
from framework.experiments.output import relative, write_csv
from framework.experiments.runner import Runner, Unit
from framework.experiments.stats import (
    KNEE_DEFINITION,
    PLATEAU_DEFINITION,
    IntervalDict,
    bootstrap_diff_ci,
    bootstrap_mean_ci,
    knee,
    plateau,
)
from framework.learning.dataset import read_dataset
from simulator.batch.talk import simulate_talk

NAME = "adapt"
VARIANTS: tuple[str, ...] = ("none", "retrain", "ensemble", "explore")
ENSEMBLE_MODELS: tuple[str, ...] = ("lgbm",)
EXPLORE_MODELS: tuple[str, ...] = ("lgbm",)
#: Exploration of the ``explore`` row (the adaptation module's default); the paper's rows use 0.
EXPLORATION = 0.5
#: The adapter's strategy and exploration per variant.
VARIANT_OPTIONS: dict[str, tuple[str, float]] = {
    "retrain": ("retrain", 0.0),
    "ensemble": ("ensemble", 0.0),
    "explore": ("retrain", EXPLORATION),
}
#: The paper's plateau talks (RF about 15, LGBM about 25).
PAPER_PLATEAU: dict[str, int] = {"rf": 15, "lgbm": 25}
#: "Similar after N talks": our plateau within this many talks of the paper's, or earlier, holds.
PLATEAU_SLACK = 5
TOLERANCE = 0.05
#: talks at the start and at the end compared for "the reward rises"
EDGE = 5


def individual_of(seed: int, repetition: int) -> tuple[int, int]:
    """(individual id, user seed) of repetition ``repetition``."""
    rng = np.random.default_rng([seed, 104_729, repetition])
    return int(rng.integers(1, 1_000_000)), int(rng.integers(0, 2**31 - 1))


def adapt_unit(
    model_path: str,
    dataset: str,
    variant: str,
    repetition: int,
    talks: int,
    rounds: int,
    seed: int,
    persona: str,
    base_samples: int,
) -> dict[str, Any]:
    """One individual, ``talks`` talks, adapting after each with ``variant``: mean reward per talk."""
    from framework.learning.user_models import load_model  # heavy: sklearn, lightgbm
    from simulator.user.persona_user import create_user  # heavy: durable_rules

    base_model = load_model(model_path).model
    individual, user_seed = individual_of(seed, repetition)
    user = create_user(persona, individual, user_seed)
    options: dict[str, Any] = {}
    if variant != "none":
        strategy, exploration = VARIANT_OPTIONS[variant]
        options = {
            "adapt": True,
            "base_dataset": read_dataset(dataset),
            "adapt_strategy": strategy,
            "adapt_options": {"base_samples": base_samples, "exploration": exploration},
        }
    # one MPC module for the whole relationship with this person, as in `hri run --adapt --talks N`
    mpc = make_mpc(base_model, 1, seed + 1000 * repetition, **options)
    rng = np.random.default_rng([seed, 15_485_863, repetition])
    means: list[float] = []
    goods: list[float] = []
    for talk in range(talks):
        strategy = GAZE_STRATEGIES[int(rng.integers(0, len(GAZE_STRATEGIES)))]
        samples = simulate_talk(
            user, lambda ctx: decide_now(mpc, ctx), rounds=rounds, gaze_strategy=strategy, talk=talk
        )
        means.append(float(np.mean([s.reward for s in samples])))
        goods.append(float(np.mean([s.label == "good" for s in samples])))
        if variant != "none":
            for s in samples:  # the planner's feedback after each round, then end of talk
                ctx = DecisionContext(
                    observation=s.before, robot_state=s.robot_before, talk=talk, round=s.round
                )
                mpc.apply_user_feedback(
                    Feedback(context=ctx, action=s.action, after=s.after, reward=s.reward, label=s.label)
                )
            mpc.adapt_now(talk)
    return {"individual": individual, "reward": means, "good_share": goods}


class Individual(TypedDict):
    """What :func:`adapt_unit` returns: one individual's talks."""

    individual: int
    #: mean reward per decision, and share of good reactions, of each talk
    reward: list[float]
    good_share: list[float]


class Run(TypedDict):
    """One (model, variant): every repetition's individual, in repetition order."""

    model: str
    variant: str
    individuals: list[Individual]


@dataclass(frozen=True)
class AdaptRaw(RawResults):
    #: one run per (model, variant), in table order
    runs: list[Run]


class Curve(TypedDict):
    """The learning curve of one (model, variant) over the individuals, and its plateau."""

    model: str
    variant: str
    #: mean reward per decision per talk over the individuals, with its 95% bootstrap band
    mean: list[float]
    low: list[float]
    high: list[float]
    #: :class:`~framework.experiments.stats.Knee` (judged) and :class:`~framework.experiments.stats.Plateau`
    plateau: dict[str, Any]
    band_plateau: dict[str, Any]
    #: mean of the first and the last ``EDGE`` talks, the gain between them, the last per individual
    first: float
    last: float
    gain: IntervalDict
    last_per_rep: list[float]


@dataclass(frozen=True)
class AdaptSummary(SectionSummary):
    #: the rewards per talk of every individual (``reward_per_talk.csv``)
    runs: list[Run]
    #: ``"<model>-<variant>"``, in table order
    curves: dict[str, Curve]


class Adapt(Experiment[AdaptRaw, AdaptSummary]):
    name = NAME
    title = "Adaptation to individuals (paper Fig. 7)"
    raw_type = AdaptRaw

    def compute(self, protocol: Protocol, runner: Runner) -> AdaptRaw:
        p = protocol
        dataset = base_dataset(runner, p)
        units: list[Unit] = []
        combos: list[tuple[str, str]] = []
        for m in p.adapt_models:
            path = model_file(runner, p, m)
            for v in VARIANTS:
                if (v == "ensemble" and m not in ENSEMBLE_MODELS) or (
                    v == "explore" and m not in EXPLORE_MODELS
                ):
                    continue
                combos.append((m, v))
                for r in range(p.repetitions):
                    units.append(
                        Unit(
                            f"{m}-{v}-{r:03d}",
                            adapt_unit,
                            {
                                "model_path": str(path),
                                "dataset": str(dataset),
                                "variant": v,
                                "repetition": r,
                                "talks": p.talks,
                                "rounds": p.rounds,
                                "seed": p.seed,
                                "persona": p.persona,
                                "base_samples": p.base_samples,
                            },
                        )
                    )
        # the expensive ones (retraining every talk) first
        units.sort(key=lambda u: (u.kwargs["variant"] == "none", u.key))
        params = {
            "talks": p.talks,
            "rounds": p.rounds,
            "seed": p.seed,
            "persona": p.persona,
            "sims": p.sims,
            "base_samples": p.base_samples,
            "model_params": {k: dict(v) for k, v in sorted(p.model_params.items())},
            "variants": {v: list(o) for v, o in VARIANT_OPTIONS.items()},
        }
        results = runner.run(NAME, params, units, label="adapt: talks with one individual")
        runs = [
            Run(
                model=m,
                variant=v,
                individuals=[
                    Individual(individual=x["individual"], reward=x["reward"], good_share=x["good_share"])
                    for x in (results[f"{m}-{v}-{r:03d}"] for r in range(p.repetitions))
                ],
            )
            for m, v in combos
        ]
        return AdaptRaw(protocol=p, runs=runs)

    def summarise(self, raw: AdaptRaw) -> AdaptSummary:
        p = raw.protocol
        curves: dict[str, Curve] = {}
        for run in raw.runs:
            m, v = run["model"], run["variant"]
            mat = np.array([x["reward"] for x in run["individuals"]])
            mean = mat.mean(axis=0)
            band = [bootstrap_mean_ci(mat[:, t], seed=p.seed + t) for t in range(p.talks)]
            first = mat[:, : min(EDGE, p.talks)].mean(axis=1)
            last = mat[:, -min(EDGE, p.talks) :].mean(axis=1)
            curves[f"{m}-{v}"] = Curve(
                model=m,
                variant=v,
                mean=mean.tolist(),
                low=[b.low for b in band],
                high=[b.high for b in band],
                plateau=knee(mat, seed=p.seed).to_dict(),
                band_plateau=plateau(mean, tolerance=TOLERANCE).to_dict(),
                first=float(first.mean()),
                last=float(last.mean()),
                gain=bootstrap_diff_ci(last, first, seed=p.seed).to_dict(),
                last_per_rep=last.tolist(),
            )
        return AdaptSummary(protocol=p, runs=raw.runs, curves=curves)

    def claims(self, summary: AdaptSummary) -> list[Claim]:
        return claims(summary.curves)

    def render(self, summary: AdaptSummary, out_dir: Path) -> list[Path]:
        """``reward_per_talk.csv``, Fig. 7 per model and ``section.json`` with the table."""
        from framework.experiments import plots  # heavy (matplotlib): rendering only

        p, curves = summary.protocol, summary.curves
        csv_path = write_csv(
            out_dir / "reward_per_talk.csv",
            ["model", "variant", "repetition", "talk", "mean_reward"],
            (
                [run["model"], run["variant"], r, t + 1, x]
                for run in summary.runs
                for r, ind in enumerate(run["individuals"])
                for t, x in enumerate(ind["reward"])
            ),
        )
        files = [csv_path]
        figures = []
        for m in p.adapt_models:
            sel = {
                f"{MODEL_TITLES.get(m, m)} {c['variant']}": (c["mean"], c["low"], c["high"])
                for c in curves.values()
                if c["model"] == m
            }
            fits = {
                f"{MODEL_TITLES.get(m, m)} {c['variant']}": (
                    c["plateau"]["talks"],
                    c["plateau"]["level"],
                    c["plateau"]["slope"],
                )
                for c in curves.values()
                if c["model"] == m and c["variant"] == "retrain" and c["plateau"]["talks"] is not None
            }
            fig = plots.learning_curves(
                sel,
                out_dir / f"fig7_{m}.png",
                plateaus={name: fit[0] for name, fit in fits.items()},
                fits=fits,
                title=f"Adaptation of {MODEL_TITLES.get(m, m)}: mean reward per talk\n"
                f"({p.repetitions} individuals, 95% bootstrap band)",
            )
            files.append(fig)
            figures.append(
                {"title": f"Fig. 7: adaptation, {MODEL_TITLES.get(m, m)}", "path": relative(fig, out_dir)}
            )
        lines = [
            "| model | variant | first {e} talks | last {e} talks | gain (95% CI) | talks to plateau: knee "
            "(95% CI) | band rule |".format(e=min(EDGE, p.talks)),
            "|---|---|---|---|---|---|---|",
        ]
        for c in curves.values():
            g = c["gain"]
            band = c["band_plateau"]["talks"]
            lines.append(
                f"| {MODEL_TITLES.get(c['model'], c['model'])} | {c['variant']} | {c['first']:.3f} | "
                f"{c['last']:.3f} | {g['estimate']:+.3f} ({g['low']:+.3f} .. {g['high']:+.3f}) | "
                f"{_knee_text(c) if g['low'] > 0 else 'no significant rise'} | "
                f"{band if band is not None else 'not reached'} |"
            )
        section: dict[str, Any] = {
            "protocol": _protocol_text(p),
            "plateau_definition": KNEE_DEFINITION.format(reps=p.repetitions, conf=0.95, boot=1000)
            + " Band rule (shown beside it, not judged): "
            + PLATEAU_DEFINITION.format(smoothing=3, tol=TOLERANCE, window=max(1, round(0.2 * p.talks))),
            "curves": curves,
            "csv": [relative(csv_path, out_dir)],
            "figures": figures,
            "tables": [
                {
                    "title": "Mean reward per decision, start vs. end, and plateau",
                    "markdown": "\n".join(lines),
                }
            ],
            "talks": p.talks,
        }
        return [*files, self.write_section(summary, out_dir, section)]


EXPERIMENT = Adapt()


def _protocol_text(p: Protocol) -> str:
    return (
        f"{p.repetitions} simulated individuals of persona {p.persona} x {p.talks} talks x {p.rounds} "
        f"rounds; after every talk: retrain on the person's samples (weight 1) + {p.base_samples} "
        f"bootstrapped base rows (weight 0.05) with the paper's greedy MPC (the reproduction), or add "
        f"a voting member ({', '.join(ENSEMBLE_MODELS)} only), or no adaptation; extra row beyond the "
        f"paper: retraining with optimistic exploration {EXPLORATION} ({', '.join(EXPLORE_MODELS)} only)"
    )


def _knee_text(curve: Curve) -> str:
    k = curve["plateau"]
    t = k["talks"]
    if t is None:
        return "not reached"
    if k.get("low") is None and k.get("high") is None:
        return str(t)
    lo = k["low"] if k.get("low") is not None else "?"
    hi = k["high"] if k.get("high") is not None else "not reached"
    return f"{t} ({lo} .. {hi})"


def claims(curves: dict[str, Curve]) -> list[Claim]:
    """Verdicts for SPEC section 9, row 4, from the learning curves."""
    out: list[Claim] = []
    for m, paper_talks in PAPER_PLATEAU.items():
        c = curves.get(f"{m}-retrain")
        if c is None:
            continue
        g = c["gain"]
        rises = g["low"] > 0
        t = c["plateau"]["talks"]
        in_time = t is not None and t <= paper_talks + PLATEAU_SLACK
        ref = curves.get(f"{m}-none")
        beats = ref is not None and c["last"] > ref["last"]
        out.append(
            Claim(
                id=f"adapt.{m}_improves",
                experiment="adapt",
                paper=paper_claim(f"adapt.{m}_improves"),
                ours=(
                    f"mean reward per decision {c['first']:.3f} (first talks) -> {c['last']:.3f} (last "
                    "talks), gain "
                    f"{g['estimate']:+.3f} (CI {g['low']:+.3f} .. {g['high']:+.3f}); plateau (knee) at talk "
                    f"{_knee_text(c)}" + (f"; no adaptation ends at {ref['last']:.3f}" if ref else "")
                ),
                verdict=grade(rises and in_time and beats, rises),
                criterion=(
                    f"holds if the gain from the first to the last {EDGE} talks has a bootstrap 95% CI "
                    "above 0, the "
                    f"plateau (the knee, see definition) comes by talk {paper_talks} + {PLATEAU_SLACK}, "
                    "and the "
                    "adapted model "
                    "ends above the non-adapting one; partly if only the gain is significant; otherwise "
                    "does not "
                    "hold. Absolute levels are not compared: our reward scale comes from a different "
                    "simulated "
                    "user"
                ),
                reason=f"significant rise: {rises}; plateau in time: {in_time}; above no adaptation: {beats}",
            )
        )
    ens, ref = curves.get("lgbm-ensemble"), curves.get("lgbm-none")
    if ens is not None and ref is not None:
        d = bootstrap_diff_ci(ens["last_per_rep"], ref["last_per_rep"], seed=1)
        worse_sig = d.high < 0
        worse = d.estimate < 0
        out.append(
            Claim(
                id="adapt.ensemble_worse",
                experiment="adapt",
                paper=paper_claim("adapt.ensemble_worse"),
                ours=(
                    f"last {EDGE} talks: ensemble {ens['last']:.3f} vs. base model {ref['last']:.3f} "
                    f"(difference {d.estimate:+.3f}, CI {d.low:+.3f} .. {d.high:+.3f})"
                ),
                verdict=grade(worse_sig, worse),
                criterion=f"mean reward per decision over the last {EDGE} talks, ensemble minus "
                "non-adapting LightGBM: holds "
                "if the bootstrap 95% CI is below 0, partly if the difference is negative but the CI "
                "includes 0, "
                "otherwise does not hold",
                reason="significantly worse"
                if worse_sig
                else "worse, not significantly"
                if worse
                else "not worse",
            )
        )
    return out

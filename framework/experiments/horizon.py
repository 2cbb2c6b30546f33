"""Beyond the paper: multi-step MPC (the paper's stated future work), per persona, paired.

Protocol. For every persona of ``Protocol.horizon_personas`` a base dataset of
``Protocol.horizon_sims`` simulated talks (random exploration, Algorithm 2) and the user model
``Protocol.horizon_model`` (LightGBM, the paper's parameters) trained on its 75% split, with the
transition and level models the MPC needs (:mod:`framework.learning.transition_model`). Then
``Protocol.horizon_experiments`` simulated people per persona talk with the robot (12 rounds),
once per setting: the objective (``labels``: the paper's cost, summed over the horizon on
transition-model predictions, beam 4; ``levels``: the multi-step objective of
:mod:`framework.decision.mpc`, exact dynamic programming) times the horizon (1, 2, 3). ``labels`` at
H=1 is the paper's greedy MPC, the reference of every comparison. Person ``i`` is the same
simulated person with the same robot gaze strategy in every setting, and the simulated person
draws each round's randomness from its own stream (common random numbers,
:mod:`simulator.behaviour.generator`), so the comparisons are paired and the differences come from the
decisions.

Per talk: the reward (sum of Eq. 1), whether the talk ends in the persona's most comfortable
robot state (:meth:`simulator.behaviour.persona.Persona.preferred_state`), the moves away from it (a
change of state made while in it), and the undo pairs (a change immediately reverted).
Comparisons: paired differences to the paper's H=1 (and, for H>1, to H=1 of the same
objective), with a percentile-bootstrap 95% CI of the mean difference and a Wilcoxon
signed-rank test (Holm-corrected over all comparisons).

Verdicts (beyond the paper, so they are the project's claims, not the paper's):

* ``horizon.non_inferior``: on the personas whose comfort is additive and who do not mind
  changes (the shipped ones: greedy is optimal there, H>1 can at best tie), the level
  objective at every H>1 earns at least the paper's H=1 minus a margin: the CI of the
  difference lies above ``-MARGIN`` (0.05 reward per talk);
* ``horizon.superior``: on the look-ahead personas (non-additive comfort or a dislike of
  changes), the level objective at every H>1 earns more than the paper's H=1: the CI lies
  above 0. Where it does not, the reason names the persona, the horizon and what the talks
  show (e.g. ending at the optimum less often). This compares objective *and* horizon at once;
* ``horizon.horizon_gain``: on the look-ahead personas, the level objective at every H>1 earns
  more than the *same objective at H=1* (the CI of that paired difference above 0), so what the
  objective (its levels, its terminal value for the rounds left) gains already at H=1 is not
  credited to the horizon. Holds if it does on every look-ahead persona, partly if on some.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NotRequired, TypedDict

import numpy as np

from framework.decision.module import Decision, DecisionContext, decide_now
from framework.experiments.claims import Claim, grade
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
from framework.experiments.stats import IntervalDict, bootstrap_mean_ci, holm, wilcoxon_pvalue
from framework.interaction.expressive_state import ExpressiveState
from framework.learning.dataset import read_dataset
from framework.learning.transition_model import LevelModel, TransitionModel
from simulator.batch.talk import Sample, simulate_talk
from simulator.behaviour.persona import load_persona

if TYPE_CHECKING:
    from framework.decision.mpc import MPCDecision

NAME = "horizon"
OBJECTIVES: tuple[str, ...] = ("labels", "levels")
#: The paper's greedy MPC: the reference of every comparison.
REFERENCE: tuple[str, int] = ("labels", 1)
#: Non-inferiority margin, reward per talk.
MARGIN = 0.05
ALPHA = 0.05
CHUNK = 50


def setting_name(objective: str, horizon: int) -> str:
    return "paper H=1" if (objective, horizon) == REFERENCE else f"{objective} H={horizon}"


def persona_protocol(p: Protocol, persona: str) -> Protocol:
    """The protocol whose base dataset and models serve ``persona`` in this study."""
    return p.replace(persona=persona, sims=p.horizon_sims)


def persona_kind(persona: str) -> str:
    """``greedy-optimal`` (additive comfort, no dislike of changes) or ``look-ahead``."""
    pp = load_persona(persona)
    return "greedy-optimal" if pp.additive and not pp.reaction.get("change_penalty") else "look-ahead"


def _talk_metrics(samples: list[Sample], optimum: ExpressiveState) -> tuple[bool, int, int]:
    """(ends at the optimum, moves away from it, undo pairs) of one talk's samples."""
    states = [s.robot_before for s in samples] + [samples[-1].robot_before.apply(samples[-1].action)]
    away = sum(1 for a, b in zip(states, states[1:], strict=False) if a == optimum and b != a)
    undo = sum(1 for a, b, c in zip(states, states[1:], states[2:], strict=False) if b != a and c == a)
    return states[-1] == optimum, away, undo


def horizon_talks(
    model_path: str,
    dataset: str,
    persona: str,
    objective: str,
    horizon: int,
    start: int,
    stop: int,
    seed: int,
    rounds: int,
) -> dict[str, Any]:
    """People ``start..stop-1`` of ``persona``, one talk each, with the MPC in one setting.

    The transition and level models come from the model file's metadata (``hri train`` and the
    experiments store them), else they are fitted on ``dataset``. LightGBM predicts with its
    own booster (``compiled="never"``, as in the paper). Returns per talk the reward, whether it
    ended at the optimum, the moves away from it and the undo pairs, and the decision times.
    """
    from framework.decision.mpc import MPCDecision  # heavy: sklearn, lightgbm
    from framework.learning.user_models import load_model  # heavy: sklearn, lightgbm
    from simulator.user.persona_user import create_user  # heavy: durable_rules

    loaded = load_model(model_path)
    meta = loaded.metadata
    options: dict[str, Any] = {"objective": objective}
    if objective == "labels" and horizon > 1:
        options["transition"] = (
            TransitionModel.from_dict(meta["transition"])
            if meta.get("transition")
            else TransitionModel().fit(read_dataset(dataset))
        )
    if objective == "levels":
        options["level_model"] = (
            LevelModel.from_dict(meta["level"])
            if meta.get("level")
            else LevelModel().fit(read_dataset(dataset))
        )
    profile = load_persona(persona)
    rewards: list[float] = []
    at_opt: list[int] = []
    away: list[int] = []
    undo: list[int] = []
    times: list[float] = []
    actions: Counter[str] = Counter()
    for i in range(start, stop):
        user_seed, strategy = experiment_seed(seed, i)
        mpc = MPCDecision(model=loaded.model, horizon=horizon, seed=seed + i, compiled="never", **options)
        mpc.prepare()
        user = create_user(persona, None, user_seed, per_round_streams=True)

        def policy(ctx: DecisionContext, _mpc: MPCDecision = mpc) -> Decision:
            t0 = time.perf_counter()
            d = decide_now(_mpc, ctx)
            times.append((time.perf_counter() - t0) * 1000.0)
            return d

        samples = simulate_talk(user, policy, rounds=rounds, gaze_strategy=strategy, talk=0)
        ended, moved, undone = _talk_metrics(samples, profile.preferred_state(strategy))
        rewards.append(float(sum(s.reward for s in samples)))
        at_opt.append(int(ended))
        away.append(moved)
        undo.append(undone)
        actions.update(s.action for s in samples)
    return {
        "rewards": rewards,
        "at_optimum": at_opt,
        "moves_away": away,
        "undo_pairs": undo,
        "decision_ms": times,
        "actions": dict(actions),
    }


def _settings(p: Protocol) -> list[tuple[str, int]]:
    return [(o, h) for o in OBJECTIVES for h in p.horizons]


class HorizonTalks(TypedDict):
    """What :func:`horizon_talks` returns (without the action counts), per person in order."""

    rewards: list[float]
    at_optimum: list[int]
    moves_away: list[int]
    undo_pairs: list[int]
    decision_ms: list[float]


@dataclass(frozen=True)
class HorizonRaw(RawResults):
    #: ``greedy-optimal`` or ``look-ahead`` per persona (:func:`persona_kind`)
    kinds: dict[str, str]
    #: persona -> setting name (:func:`setting_name`) -> the talks of every person
    talks: dict[str, dict[str, HorizonTalks]]


class Difference(TypedDict):
    """A paired difference of reward per talk: its mean, 95% CI and Wilcoxon p-value."""

    mean_diff: float
    ci: IntervalDict
    p: float


class Comparison(Difference):
    """A setting of a persona against a reference setting; ``p_holm`` over every comparison."""

    persona: str
    setting: str
    objective: str
    horizon: int
    vs: str
    p_holm: float


class SettingRow(TypedDict):
    """One row of a persona's table."""

    objective: str
    horizon: int
    reward_mean: float
    reward_ci: IntervalDict
    at_optimum: float
    moves_away: float
    undo_pairs: float
    decision_ms_median: float
    decision_ms_p99: float
    #: against the paper's H=1 (every setting but the reference) and the same objective's H=1 (H>1)
    vs_paper: NotRequired[Comparison]
    vs_h1: NotRequired[Comparison]


class PersonaSummary(TypedDict):
    kind: str
    settings: dict[str, SettingRow]


@dataclass(frozen=True)
class HorizonSummary(SectionSummary):
    #: the raw talks (``horizon.csv``)
    talks: dict[str, dict[str, HorizonTalks]]
    summary: dict[str, PersonaSummary]
    comparisons: list[Comparison]
    findings: list[str]
    margin: float


def _compare(x: np.ndarray, ref: np.ndarray, seed: int) -> Difference:
    d = x - ref
    return Difference(
        mean_diff=float(d.mean()), ci=bootstrap_mean_ci(d, seed=seed).to_dict(), p=wilcoxon_pvalue(x, ref)
    )


class Horizon(Experiment[HorizonRaw, HorizonSummary]):
    name = NAME
    title = "Prediction horizon (beyond the paper)"
    raw_type = HorizonRaw

    def compute(self, protocol: Protocol, runner: Runner) -> HorizonRaw:
        p = protocol
        m = p.horizon_model
        settings = _settings(p)
        units: list[Unit] = []
        for persona in p.horizon_personas:
            pp = persona_protocol(p, persona)
            path = model_file(runner, pp, m)
            dataset = base_dataset(runner, pp)
            for obj, h in settings:
                for a, b in chunks(p.horizon_experiments, CHUNK):
                    units.append(
                        Unit(
                            f"{persona}-{obj}-h{h}-{a:05d}-{b:05d}",
                            horizon_talks,
                            {
                                "model_path": str(path),
                                "dataset": str(dataset),
                                "persona": persona,
                                "objective": obj,
                                "horizon": h,
                                "start": a,
                                "stop": b,
                                "seed": p.seed,
                                "rounds": p.rounds,
                            },
                        )
                    )
        # the expensive ones (label objective, beam over the classifier) first
        units.sort(key=lambda u: (u.kwargs["objective"] != "labels", -int(u.kwargs["horizon"]), u.key))
        params = {
            "experiments": p.horizon_experiments,
            "rounds": p.rounds,
            "seed": p.seed,
            "sims": p.horizon_sims,
            "model": m,
            "personas": list(p.horizon_personas),
            "model_params": {k: dict(v) for k, v in sorted(p.model_params.items())},
        }
        results = runner.run(NAME, params, units, label="horizon: MPC settings per persona")

        def merged(persona: str, obj: str, h: int) -> HorizonTalks:
            keys = sorted(u.key for u in units if u.key.startswith(f"{persona}-{obj}-h{h}-"))
            acc = HorizonTalks(rewards=[], at_optimum=[], moves_away=[], undo_pairs=[], decision_ms=[])
            for k in keys:
                acc["rewards"] += results[k]["rewards"]
                acc["at_optimum"] += results[k]["at_optimum"]
                acc["moves_away"] += results[k]["moves_away"]
                acc["undo_pairs"] += results[k]["undo_pairs"]
                acc["decision_ms"] += results[k]["decision_ms"]
            return acc

        return HorizonRaw(
            protocol=p,
            kinds={persona: persona_kind(persona) for persona in p.horizon_personas},
            talks={
                persona: {setting_name(o, h): merged(persona, o, h) for o, h in settings}
                for persona in p.horizon_personas
            },
        )

    def summarise(self, raw: HorizonRaw) -> HorizonSummary:
        p = raw.protocol
        settings = _settings(p)
        data = raw.talks
        ref_name = setting_name(*REFERENCE)
        summary: dict[str, PersonaSummary] = {}
        # (persona, setting, horizon, row key, reference setting, difference): Holm-corrected together
        pending: list[tuple[str, str, int, str, str, Difference]] = []
        for pi, persona in enumerate(p.horizon_personas):
            rows: dict[str, SettingRow] = {}
            ref = np.asarray(data[persona][ref_name]["rewards"])
            for si, (obj, h) in enumerate(settings):
                name = setting_name(obj, h)
                d = data[persona][name]
                r = np.asarray(d["rewards"])
                rows[name] = SettingRow(
                    objective=obj,
                    horizon=h,
                    reward_mean=float(r.mean()),
                    reward_ci=bootstrap_mean_ci(r, seed=p.seed).to_dict(),
                    at_optimum=float(np.mean(d["at_optimum"])),
                    moves_away=float(np.mean(d["moves_away"])),
                    undo_pairs=float(np.mean(d["undo_pairs"])),
                    decision_ms_median=float(np.median(d["decision_ms"])),
                    decision_ms_p99=float(np.percentile(d["decision_ms"], 99)),
                )
                if name != ref_name:
                    pending.append(
                        (persona, name, h, "vs_paper", ref_name, _compare(r, ref, p.seed + 101 * pi + si))
                    )
                if h > 1:
                    same = np.asarray(data[persona][setting_name(obj, 1)]["rewards"])
                    pending.append(
                        (
                            persona,
                            name,
                            h,
                            "vs_h1",
                            setting_name(obj, 1),
                            _compare(r, same, p.seed + 7 + 101 * pi + si),
                        )
                    )
            summary[persona] = PersonaSummary(kind=raw.kinds[persona], settings=rows)
        comparisons: list[Comparison] = []
        adjusted = holm([c["p"] for *_, c in pending])
        for (persona, name, h, _, vs, c), ph in zip(pending, adjusted, strict=True):
            objective = summary[persona]["settings"][name]["objective"]
            comparisons.append(
                Comparison(
                    persona=persona,
                    setting=name,
                    objective=objective,
                    horizon=h,
                    vs=vs,
                    **c,
                    p_holm=float(ph),
                )
            )
        # a row shows the comparison with its reference setting; for the label objective the paper's H=1 is
        # also the objective's own H=1, so both of its columns show the second of the two (equal but for the
        # bootstrap seed), as this section always has
        by_reference = {(c["persona"], c["setting"], c["vs"]): c for c in comparisons}
        for persona, name, _, key, vs, _ in pending:
            row = summary[persona]["settings"][name]
            if key == "vs_paper":
                row["vs_paper"] = by_reference[(persona, name, vs)]
            else:
                row["vs_h1"] = by_reference[(persona, name, vs)]
        return HorizonSummary(
            protocol=p,
            talks=data,
            summary=summary,
            comparisons=comparisons,
            findings=findings(summary, p),
            margin=MARGIN,
        )

    def claims(self, summary: HorizonSummary) -> list[Claim]:
        return claims(summary.summary, summary.margin)

    def render(self, summary: HorizonSummary, out_dir: Path) -> list[Path]:
        """``horizon.csv``, the paired differences' figure and ``section.json`` with a table per persona."""
        from framework.experiments import plots  # heavy (matplotlib): rendering only

        p, m, personas = summary.protocol, summary.protocol.horizon_model, summary.summary
        settings = _settings(p)
        csv_path = write_csv(
            out_dir / "horizon.csv",
            [
                "persona",
                "objective",
                "horizon",
                "person",
                "at_optimum",
                "moves_away",
                "undo_pairs",
                "reward_sum",
            ],
            (
                [persona, obj, h, i, d["at_optimum"][i], d["moves_away"][i], d["undo_pairs"][i], r]
                for persona in p.horizon_personas
                for obj, h in settings
                for d in [summary.talks[persona][setting_name(obj, h)]]
                for i, r in enumerate(d["rewards"])
            ),
        )
        figure_data = {
            f"{persona} ({personas[persona]['kind']})": {
                name: (
                    row["vs_paper"]["mean_diff"],
                    row["vs_paper"]["ci"]["low"],
                    row["vs_paper"]["ci"]["high"],
                )
                for name, row in personas[persona]["settings"].items()
                if "vs_paper" in row
            }
            for persona in p.horizon_personas
        }
        fig = plots.paired_differences(
            figure_data,
            out_dir / "horizon.png",
            lines=(0.0, -summary.margin),
            title=f"Reward per talk minus the paper's greedy MPC (H=1), {MODEL_TITLES.get(m, m)}, "
            f"{p.horizon_experiments} paired people per persona (95% bootstrap CI)",
            ylabel="paired difference, reward per talk",
        )
        kinds = ", ".join(f"{x} ({personas[x]['kind']})" for x in p.horizon_personas)
        section: dict[str, Any] = {
            "protocol": _protocol_text(p, kinds),
            "summary": personas,
            "comparisons": summary.comparisons,
            "findings": summary.findings,
            "csv": [relative(csv_path, out_dir)],
            "figures": [
                {"title": "Paired differences to the paper's H=1 per persona", "path": relative(fig, out_dir)}
            ],
            "tables": [
                {"title": f"{persona} ({personas[persona]['kind']})", "markdown": _table(personas[persona])}
                for persona in p.horizon_personas
            ],
            "margin": summary.margin,
        }
        return [csv_path, fig, self.write_section(summary, out_dir, section)]


EXPERIMENT = Horizon()


def _protocol_text(p: Protocol, kinds: str) -> str:
    m = p.horizon_model
    return (
        f"{p.horizon_experiments} simulated people x {p.rounds} rounds per persona and setting; "
        f"personas {kinds}; each with its own "
        f"base dataset of {p.horizon_sims} talks and model {m}; objectives 'labels' (the paper's cost "
        "summed over the horizon on transition-model predictions, beam 4, discount 0.9) and 'levels' "
        "(predicted level of the user's next observation per robot state, observation held, discount "
        f"0.9, change cost 0.01, terminal value for the rounds left, exact DP), H in "
        f"{', '.join(map(str, p.horizons))}; the same people, gaze strategies and per-round random "
        "streams in every setting (paired); reference: the paper's greedy MPC (labels, H=1). Decision "
        "times here are wall clock inside the parallel run (LightGBM's own booster, jobs sharing the "
        "cores): `benchmarks/bench_decision.py` measures decision time"
    )


def _ci(c: Comparison) -> str:
    return f"{c['mean_diff']:+.3f} ({c['ci']['low']:+.3f} .. {c['ci']['high']:+.3f}), p={c['p_holm']:.2g}"


def _table(s: PersonaSummary) -> str:
    lines = [
        "| setting | reward per talk (95% CI) | minus paper H=1 (95% CI), Holm p | minus "
        "same-objective H=1 | ends at optimum | moves away / talk | undo pairs / talk | decision ms "
        "(median, in the parallel run) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in s["settings"].items():
        ci = r["reward_ci"]
        lines.append(
            f"| {name} | {r['reward_mean']:.3f} ({ci['low']:.3f} .. {ci['high']:.3f}) | "
            f"{_ci(r['vs_paper']) if 'vs_paper' in r else '(reference)'} | "
            f"{_ci(r['vs_h1']) if 'vs_h1' in r else '-'} | {r['at_optimum']:.0%} | {r['moves_away']:.2f} | "
            f"{r['undo_pairs']:.2f} | {r['decision_ms_median']:.2f} |"
        )
    return "\n".join(lines)


def findings(summary: dict[str, PersonaSummary], p: Protocol) -> list[str]:
    """What the numbers say beyond the two verdicts (label objective, horizon vs objective)."""
    out = []
    for persona, s in summary.items():
        rows = s["settings"]
        for h in p.horizons:
            if h == 1:
                continue
            lab, lev = rows.get(f"labels H={h}"), rows.get(f"levels H={h}")
            if lab is not None and lev is not None:
                out.append(
                    f"{persona}: H={h} with the label objective {_ci(lab['vs_paper'])} vs the paper's H=1 "
                    f"(ends at the optimum {lab['at_optimum']:.0%}, {lab['moves_away']:.2f} moves away and "
                    f"{lab['undo_pairs']:.2f} undo pairs per talk); with the level objective "
                    f"{_ci(lev['vs_paper'])} ({lev['at_optimum']:.0%}, {lev['moves_away']:.2f}, "
                    f"{lev['undo_pairs']:.2f}); level objective H={h} minus its own H=1: {_ci(lev['vs_h1'])}"
                )
        if s["kind"] == "look-ahead":
            out.append(_horizon_gain_finding(persona, s))
    return out


def _levels_above_h1(s: PersonaSummary) -> list[tuple[str, SettingRow]]:
    """The level objective's H>1 rows of a persona that were compared with its own H=1."""
    return [
        (name, row)
        for name, row in s["settings"].items()
        if row["objective"] == "levels" and row["horizon"] > 1 and "vs_h1" in row
    ]


def _objective_gain(s: PersonaSummary) -> str:
    """The level objective's H=1 minus the paper's H=1: what the objective gains at no horizon."""
    h1 = s["settings"].get(setting_name("levels", 1))
    return _ci(h1["vs_paper"]) if h1 is not None and "vs_paper" in h1 else "-"


def _horizon_pays(rows: list[tuple[str, SettingRow]]) -> bool:
    return bool(rows) and all(row["vs_h1"]["ci"]["low"] > 0 for _, row in rows)


def _horizon_gain_finding(persona: str, s: PersonaSummary) -> str:
    """What the horizon itself adds on a look-ahead persona, apart from what the objective adds at H=1."""
    rows = _levels_above_h1(s)
    gains = "; ".join(f"{name} minus levels H=1: {_ci(row['vs_h1'])}" for name, row in rows)
    verdict = (
        "the horizon adds to the objective"
        if _horizon_pays(rows)
        else "the horizon adds nothing significant: the gain over the paper's H=1 is the objective's "
        "(levels, terminal value), not the horizon's"
    )
    return (
        f"{persona} (look-ahead): levels H=1 minus the paper's H=1 (the objective alone, no look-ahead): "
        f"{_objective_gain(s)}; {gains or 'no H>1 rows'}: {verdict}"
    )


def claims(summary: dict[str, PersonaSummary], margin: float = MARGIN) -> list[Claim]:
    """The two verdicts of the horizon study (see module docs), from the personas' summaries."""
    out: list[Claim] = []
    for kind, cid, text, bound in (
        (
            "greedy-optimal",
            "horizon.non_inferior",
            f"beyond the paper: where greedy is optimal (the shipped personas), multi-step MPC (level "
            f"objective, H>1) earns at least the paper's H=1 (95% CI of the difference above -{margin:g})",
            -margin,
        ),
        (
            "look-ahead",
            "horizon.superior",
            "beyond the paper: on personas where looking ahead matters, multi-step MPC "
            "(level objective, H>1) earns more than the paper's H=1 (label objective, H=1: objective "
            "and horizon differ together; horizon.horizon_gain separates the horizon) (95% CI of the "
            "difference above 0)",
            0.0,
        ),
    ):
        checks = []
        for persona, s in summary.items():
            if s["kind"] != kind:
                continue
            for name, row in s["settings"].items():
                if row["objective"] == "levels" and row["horizon"] > 1:
                    checks.append((persona, name, row))
        if not checks:
            continue
        ok = [row["vs_paper"]["ci"]["low"] > bound for _, _, row in checks]
        means_ok = [row["vs_paper"]["mean_diff"] > bound for _, _, row in checks]
        ours = "; ".join(f"{persona} {name}: {_ci(row['vs_paper'])}" for persona, name, row in checks)
        failed = [c for c, good in zip(checks, ok, strict=True) if not good]
        if not failed:
            reason = f"all {len(checks)} CIs above {bound:+g}"
        else:
            why = []
            for persona, name, row in failed:
                ref = summary[persona]["settings"][setting_name(*REFERENCE)]
                why.append(
                    f"{persona} {name}: CI low {row['vs_paper']['ci']['low']:+.3f}; ends at the optimum "
                    f"{row['at_optimum']:.0%} vs {ref['at_optimum']:.0%} with the paper's H=1, "
                    f"{row['moves_away']:.2f} moves away per talk"
                    + (
                        " (the paper's H=1 already ends at the optimum as often: nothing to gain)"
                        if row["at_optimum"] <= ref["at_optimum"] + 1e-9 and bound >= 0
                        else ""
                    )
                    + (
                        " (ends at the optimum less often than the paper's H=1: the level model ranks "
                        "another state first)"
                        if row["at_optimum"] < ref["at_optimum"] - 1e-9
                        else ""
                    )
                )
            reason = f"{len(failed)} of {len(checks)} fail: " + "; ".join(why)
        crit = (
            f"for every {kind} persona and every H>1 with the level objective, the paired bootstrap "
            f"95% CI of (reward per talk) minus the paper's H=1 lies above {bound:+g}: holds if all do, "
            f"partly if every mean difference is above {bound:+g}, otherwise does not hold"
        )
        out.append(
            Claim(
                id=cid,
                experiment=NAME,
                paper=text,
                ours=ours,
                verdict=grade(all(ok), all(means_ok)),
                criterion=crit,
                reason=reason,
            )
        )
    gain = horizon_gain_claim(summary)
    return out if gain is None else [*out, gain]


def horizon_gain_claim(summary: dict[str, PersonaSummary]) -> Claim | None:
    """``horizon.horizon_gain``: the level objective at H>1 minus the same objective at H=1, per
    look-ahead persona (``None`` without look-ahead personas with H>1 rows)."""
    personas = {p: _levels_above_h1(s) for p, s in summary.items() if s["kind"] == "look-ahead"}
    personas = {p: rows for p, rows in personas.items() if rows}
    if not personas:
        return None
    pays = {p: _horizon_pays(rows) for p, rows in personas.items()}
    ours = "; ".join(
        f"{p} {name} minus levels H=1: {_ci(row['vs_h1'])}"
        for p, rows in personas.items()
        for name, row in rows
    )
    lacking = [p for p, ok in pays.items() if not ok]
    if not lacking:
        reason = f"the horizon adds to the objective on all {len(personas)} look-ahead personas"
    else:
        why = [
            f"{p}: "
            + ", ".join(f"{name} CI low {row['vs_h1']['ci']['low']:+.3f}" for name, row in personas[p])
            + f"; levels H=1 minus the paper's H=1 is already {_objective_gain(summary[p])}: that gain is "
            "the objective's (levels, terminal value for the rounds left), not the horizon's"
            for p in lacking
        ]
        reason = (
            f"{len(lacking)} of {len(personas)} look-ahead personas gain nothing from the horizon: "
            + "; ".join(why)
        )
    return Claim(
        id="horizon.horizon_gain",
        experiment=NAME,
        paper="beyond the paper: on personas where looking ahead matters, the horizon itself pays: the level "
        "objective at H>1 earns more than the same objective at H=1 (95% CI of the difference above 0), so a "
        "gain of the objective or its terminal value is not credited to the horizon",
        ours=ours,
        verdict=grade(all(pays.values()), any(pays.values())),
        criterion="per look-ahead persona, the paired bootstrap 95% CI of (reward per talk, level objective "
        "at H) minus (level objective at H=1) lies above 0 for every H>1: holds if it does on every "
        "look-ahead persona, partly if on some, otherwise does not hold",
        reason=reason,
    )

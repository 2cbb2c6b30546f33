"""Reinforcement learning on the simulator, compared with MPC (the paper's stated next step).

Two small learners, both pure NumPy, trained on :class:`simulator.batch.environment.HriInterviewEnv`
(observation = the 37 state features, action = one of the 14 adaptive actions, reward = Eq. 1,
12 rounds per episode) with the persona's population (a new simulated person and gaze strategy
each episode):

* :class:`LinUCB` - a linear contextual bandit (Li et al., 2010): one ridge regression of the
  immediate reward per action, choosing ``argmax theta_a x + alpha sqrt(x' A_a^-1 x)``. Like
  MPC with H = 1 it optimises the next reward only, but it learns the reward directly from
  interaction instead of from a model of the expert system's labels.
* :class:`LinearQ` - Q-learning with a linear function approximation per action
  (semi-gradient, epsilon-greedy with a linearly decaying epsilon, discount 0.9): it values
  delayed effects, like a horizon > 1.

After ``Protocol.rl_episodes`` training episodes each learner is frozen and acts greedily in the
evaluation's experiments (the same people and gaze strategies as Fig. 5, reset through the
environment's ``user_seed`` / ``gaze_strategy`` options), so its reward per experiment is
paired with the MPC module's: the report gives a Wilcoxon signed-rank test against MPC with
LightGBM and the bootstrap CI of the mean difference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from framework.experiments import evaluate
from framework.experiments.common import MODEL_TITLES, Protocol, experiment_seed
from framework.experiments.evaluate import RewardStats
from framework.experiments.experiment import Experiment, RawResults, SectionSummary
from framework.experiments.output import relative, write_csv
from framework.experiments.runner import Runner, Unit
from framework.experiments.stats import IntervalDict, bootstrap_mean_ci, describe, holm, wilcoxon_pvalue
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS

NAME = "rl"
LEARNERS: tuple[str, ...] = ("linucb", "linear_q")
N_ACTIONS = 14


def features(obs: np.ndarray) -> np.ndarray:
    """Observation scaled to [0, 1] by the schema's ranges, plus a bias term."""
    from simulator.batch.environment import OBS_HIGH, OBS_LOW  # heavy: gymnasium

    x = (np.asarray(obs, dtype=np.float64) - OBS_LOW) / np.maximum(OBS_HIGH - OBS_LOW, 1e-9)
    return np.append(x, 1.0)


class LinUCB:
    """Disjoint LinUCB with ridge ``lam`` and exploration ``alpha`` (Sherman-Morrison updates)."""

    def __init__(
        self, dim: int, n_actions: int = N_ACTIONS, *, alpha: float = 1.0, lam: float = 1.0, seed: int = 0
    ) -> None:
        self.alpha = alpha
        self.A_inv = np.stack([np.eye(dim) / lam for _ in range(n_actions)])
        self.b = np.zeros((n_actions, dim))
        self.rng = np.random.default_rng(seed)

    def theta(self) -> np.ndarray:
        out: np.ndarray = np.einsum("aij,aj->ai", self.A_inv, self.b)
        return out

    def act(self, x: np.ndarray, explore: bool = True) -> int:
        mean = self.theta() @ x
        if explore:
            width = np.sqrt(np.einsum("i,aij,j->a", x, self.A_inv, x))
            mean = mean + self.alpha * width
        best = np.flatnonzero(mean >= mean.max() - 1e-12)
        return int(self.rng.choice(best))

    def update(self, x: np.ndarray, a: int, r: float, x_next: np.ndarray | None, done: bool) -> None:
        Ai = self.A_inv[a]
        v = Ai @ x
        self.A_inv[a] = Ai - np.outer(v, v) / (1.0 + x @ v)
        self.b[a] += r * x


class LinearQ:
    """Linear Q-learning: ``Q(s, a) = w_a . x(s)``, epsilon-greedy, semi-gradient updates."""

    def __init__(
        self,
        dim: int,
        n_actions: int = N_ACTIONS,
        *,
        gamma: float = 0.9,
        lr: float = 0.02,
        eps_start: float = 1.0,
        eps_end: float = 0.05,
        decay_steps: int = 10_000,
        seed: int = 0,
    ) -> None:
        self.w = np.zeros((n_actions, dim))
        self.gamma, self.lr = gamma, lr
        self.eps_start, self.eps_end, self.decay_steps = eps_start, eps_end, max(1, decay_steps)
        self.steps = 0
        self.rng = np.random.default_rng(seed)

    def act(self, x: np.ndarray, explore: bool = True) -> int:
        if explore:
            frac = min(1.0, self.steps / self.decay_steps)
            eps = self.eps_start + frac * (self.eps_end - self.eps_start)
            if self.rng.random() < eps:
                return int(self.rng.integers(0, self.w.shape[0]))
        q = self.w @ x
        best = np.flatnonzero(q >= q.max() - 1e-12)
        return int(self.rng.choice(best))

    def update(self, x: np.ndarray, a: int, r: float, x_next: np.ndarray | None, done: bool) -> None:
        target = r if done or x_next is None else r + self.gamma * float(np.max(self.w @ x_next))
        err = target - float(self.w[a] @ x)
        self.w[a] += self.lr * err * x / max(1.0, float(x @ x))
        self.steps += 1


def make_learner(name: str, dim: int, episodes: int, rounds: int, seed: int) -> LinUCB | LinearQ:
    if name == "linucb":
        return LinUCB(dim, alpha=1.0, seed=seed)
    if name == "linear_q":
        return LinearQ(dim, decay_steps=int(0.7 * episodes * rounds), seed=seed)
    raise ValueError(f"unknown learner {name!r} (known: {', '.join(LEARNERS)})")


def rl_unit(
    learner: str, episodes: int, experiments: int, rounds: int, seed: int, persona: str
) -> dict[str, Any]:
    """Train ``learner`` for ``episodes`` talks, then evaluate it greedily on the evaluation's people."""
    from simulator.batch.environment import HriInterviewEnv  # heavy: gymnasium

    env = HriInterviewEnv(persona, rounds=rounds)
    dim = int(np.prod(env.observation_space.shape or (0,))) + 1
    agent = make_learner(learner, dim, episodes, rounds, seed)
    train_returns: list[float] = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed * 1_000_003 + ep)
        x = features(obs)
        total, done = 0.0, False
        while not done:
            a = agent.act(x, explore=True)
            obs, r, done, _, _ = env.step(a)
            x_next = features(obs)
            agent.update(x, a, float(r), x_next, done)
            x, total = x_next, total + float(r)
        train_returns.append(total)
    eval_returns: list[float] = []
    actions = np.zeros(N_ACTIONS, dtype=int)
    for i in range(experiments):
        user_seed, strategy = experiment_seed(seed, i)
        obs, _ = env.reset(seed=i, options={"user_seed": user_seed, "gaze_strategy": strategy})
        x, total, done = features(obs), 0.0, False
        while not done:
            a = agent.act(x, explore=False)
            actions[a] += 1
            obs, r, done, _, _ = env.step(a)
            x, total = features(obs), total + float(r)
        eval_returns.append(total)
    return {"train_returns": train_returns, "eval_returns": eval_returns, "actions": actions.tolist()}


class Learned(TypedDict):
    """What :func:`rl_unit` returns for one learner."""

    #: return (sum of Eq. 1) of every training episode and of every evaluation experiment
    train_returns: list[float]
    eval_returns: list[float]
    #: how often each adaptive action was chosen in evaluation
    actions: list[int]


@dataclass(frozen=True)
class RLRaw(RawResults):
    learners: dict[str, Learned]
    #: MPC's reward per evaluation experiment with the reference models (the evaluation's talks)
    mpc: dict[str, list[float]]


class RLComparison(TypedDict):
    """A learner against MPC with LightGBM on the same people."""

    learner: str
    vs: str
    mean_diff: float
    p: float
    ci: IntervalDict
    p_holm: float


@dataclass(frozen=True)
class RLSummary(SectionSummary):
    #: reward per evaluation experiment of every policy (the MPC references, then the learners)
    rewards: dict[str, list[float]]
    summary: dict[str, RewardStats]
    comparisons: list[RLComparison]
    #: training episodes per block, and each learner's mean return per block with a 95% band
    block: int
    training: dict[str, tuple[list[float], list[float], list[float]]]
    findings: list[str]


class RL(Experiment[RLRaw, RLSummary]):
    name = NAME
    title = "Reinforcement learning vs. MPC (beyond the paper)"
    raw_type = RLRaw

    def compute(self, protocol: Protocol, runner: Runner) -> RLRaw:
        p = protocol
        units = [
            Unit(
                name,
                rl_unit,
                {
                    "learner": name,
                    "episodes": p.rl_episodes,
                    "experiments": p.experiments,
                    "rounds": p.rounds,
                    "seed": p.seed,
                    "persona": p.persona,
                },
            )
            for name in LEARNERS
        ]
        params = {
            "episodes": p.rl_episodes,
            "experiments": p.experiments,
            "rounds": p.rounds,
            "seed": p.seed,
            "persona": p.persona,
        }
        results = runner.run(NAME, params, units, label="rl: train and evaluate learners")
        refs = [m for m in ("lgbm", "random") if m in p.models]
        learners = {
            name: Learned(
                train_returns=r["train_returns"], eval_returns=r["eval_returns"], actions=r["actions"]
            )
            for name, r in results.items()
        }
        return RLRaw(protocol=p, learners=learners, mpc=evaluate.model_rewards(runner, p, tuple(refs)))

    def summarise(self, raw: RLRaw) -> RLSummary:
        p = raw.protocol
        rewards = {f"MPC {MODEL_TITLES[m]}": r for m, r in raw.mpc.items()}
        rewards.update({name: raw.learners[name]["eval_returns"] for name in LEARNERS})
        groups = {k: np.asarray(v) for k, v in rewards.items()}
        summary = {
            k: RewardStats(**describe(v), ci=bootstrap_mean_ci(v, seed=p.seed).to_dict())
            for k, v in groups.items()
        }
        pending: list[tuple[str, float, float, IntervalDict]] = []
        if "lgbm" in raw.mpc:
            ref = groups[f"MPC {MODEL_TITLES['lgbm']}"]
            for name in LEARNERS:
                d = groups[name] - ref
                pending.append(
                    (
                        name,
                        float(d.mean()),
                        wilcoxon_pvalue(groups[name], ref),
                        bootstrap_mean_ci(d, seed=p.seed + 5).to_dict(),
                    )
                )
        comparisons = [
            RLComparison(learner=name, vs="MPC LightGBM", mean_diff=diff, p=pval, ci=ci, p_holm=float(ph))
            for (name, diff, pval, ci), ph in zip(pending, holm([c[2] for c in pending]), strict=True)
        ]
        # training curves: mean return per block of episodes, with a normal-theory 95% band
        block = max(1, p.rl_episodes // 30)
        training = {}
        for name in LEARNERS:
            tr = np.asarray(raw.learners[name]["train_returns"])
            n = len(tr) // block
            mat = tr[: n * block].reshape(n, block)
            m = mat.mean(axis=1)
            se = mat.std(axis=1, ddof=1) / np.sqrt(block) if block > 1 else np.zeros(n)
            training[name] = (m.tolist(), (m - 1.96 * se).tolist(), (m + 1.96 * se).tolist())
        findings = [
            f"{c['learner']} - {c['vs']}: mean difference {c['mean_diff']:+.3f} per experiment (95% CI "
            f"{c['ci']['low']:+.3f} .. {c['ci']['high']:+.3f}), Wilcoxon p={c['p']:.3g} (Holm "
            f"{c['p_holm']:.3g}): "
            + (
                "RL better"
                if c["p_holm"] < 0.05 and c["mean_diff"] > 0
                else "MPC better"
                if c["p_holm"] < 0.05
                else "no significant difference"
            )
            for c in comparisons
        ]
        top = {
            name: [ADAPTIVE_ACTIONS[i] for i in np.argsort(raw.learners[name]["actions"])[::-1][:3]]
            for name in LEARNERS
        }
        findings += [f"{name} in evaluation mostly chose: {', '.join(top[name])}" for name in LEARNERS]
        return RLSummary(
            protocol=p,
            rewards=rewards,
            summary=summary,
            comparisons=comparisons,
            block=block,
            training=training,
            findings=findings,
        )

    def render(self, summary: RLSummary, out_dir: Path) -> list[Path]:
        """``rl_eval.csv``, the training curves, the evaluation's box plots and ``section.json``."""
        from framework.experiments import plots  # heavy (matplotlib): rendering only

        p, block = summary.protocol, summary.block
        curves: dict[str, tuple[Any, Any, Any]] = {
            f"{name} (training, blocks of {block} episodes)": band for name, band in summary.training.items()
        }
        n = len(next(iter(summary.training.values()))[0])
        for k, s in summary.summary.items():
            if k.startswith("MPC"):
                curves[f"{k} (evaluation mean)"] = (
                    np.full(n, s["mean"]),
                    np.full(n, s["ci"]["low"]),
                    np.full(n, s["ci"]["high"]),
                )
        fig1 = plots.learning_curves(
            curves,
            out_dir / "rl_training.png",
            xlabel=f"block of {block} training episodes",
            ylabel="return per episode (sum of Eq. 1)",
            title="RL learners on the simulator (training) vs. MPC (evaluation)",
        )
        fig2 = plots.box_plot(
            summary.rewards,
            out_dir / "rl_vs_mpc.png",
            ylabel="reward per experiment",
            title=f"Evaluation: {p.experiments} experiments, the same people for every policy",
            highlight=[k for k in summary.rewards if "LightGBM" in k],
        )
        csv_path = write_csv(
            out_dir / "rl_eval.csv",
            ["policy", "experiment", "reward_sum"],
            ([k, i, r] for k, v in summary.rewards.items() for i, r in enumerate(v)),
        )
        lines = ["| policy | mean (95% CI) | median | Q1 | Q3 |", "|---|---|---|---|---|"]
        for k, s in summary.summary.items():
            lines.append(
                f"| {k} | {s['mean']:.3f} ({s['ci']['low']:.3f} .. {s['ci']['high']:.3f}) | "
                f"{s['median']:.3f} | {s['q1']:.3f} | {s['q3']:.3f} |"
            )
        section: dict[str, Any] = {
            "protocol": (
                f"LinUCB (alpha 1, ridge 1) and linear Q-learning (gamma 0.9, epsilon 1 -> 0.05) trained for "
                f"{p.rl_episodes} episodes (talks of {p.rounds} rounds, a new person of persona {p.persona} "
                "each), "
                f"then evaluated greedily on the {p.experiments} people of the evaluation"
            ),
            "summary": summary.summary,
            "comparisons": summary.comparisons,
            "findings": summary.findings,
            "csv": [relative(csv_path, out_dir)],
            "figures": [
                {"title": "RL training curves", "path": relative(fig1, out_dir)},
                {"title": "RL vs. MPC in evaluation", "path": relative(fig2, out_dir)},
            ],
            "tables": [{"title": "Reward per evaluation experiment", "markdown": "\n".join(lines)}],
        }
        return [fig1, fig2, csv_path, self.write_section(summary, out_dir, section)]


EXPERIMENT = RL()

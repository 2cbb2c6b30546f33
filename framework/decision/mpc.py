"""The MPC decision module (the paper's Algorithm 1), registered as ``"mpc"``.

At every decision point:

1. ``adaptive_decision`` - the user model predicts the user's reaction (probabilities of
   ``bad``, ``neutral``, ``good``) to **every** candidate action in the current state, in one
   batched call over the candidate matrix (:func:`framework.interaction.features.candidate_matrix`);
2. ``get_best_action`` - a cost function turns predictions into scores and the best is chosen;
3. after the next round, ``apply_user_feedback`` receives the outcome: the reward of Eq. 1 the
   *run* computed once from what was observed before and after the action (with the run's
   coefficients, ``SessionConfig.reward``; :mod:`framework.decision.episode`) and the judge's
   label, and keeps the sample for adaptation. It does not compute a reward itself.

**The** ``reward`` **option** (a :class:`framework.interaction.reward.RewardFunction` or a mapping
``{"alpha": {...}, "beta": {...}}`` replacing some of the paper's coefficients) is the reward the
MPC *plans* with: the ``reward`` cost function and the ``levels`` objective's weights use it. It
changes no reward the run reports (``FeedbackScored.reward``, the transcript, what adaptation
learns from): those are the run's. Unset, the MPC plans with the reward the run provides (its
own, the paper's by default). With the ``labels`` objective and the ``quality`` or ``p_good``
cost (the default at H=1) it has no effect at all.

**Cost functions** (:data:`COST_FUNCTIONS`, a plug-in kind: entry point group
``adaptive_hri.mpc_costs``; higher is better), built by the registry with ``cost_options``:

``quality`` (default)
    expected quality of the reaction: ``sum_k p_k * v_k`` with label values
    ``bad = -1, neutral = 0, good = 1`` (option ``label_values`` changes some of them).
``p_good``
    probability of a good reaction (option ``label``: of another label).
``reward``
    the predicted Eq.-1 reward: the transition model predicts the emotion and gaze shares
    after the action, and Eq. 1 scores their change (needs a transition model).

A plug-in cost is a :class:`Cost` subclass registered with ``@register_cost_function`` (or
declared as an entry point); a callable ``cost(proba, states, next_states, reward) -> scores``
can also be passed as ``cost`` directly.

**Objectives.** ``objective="labels"`` is the paper's: each step is scored by the cost function
of the predicted reaction label. ``objective="levels"`` (the default for H>1,
:func:`plan_levels`) scores the *level* the user is predicted to be at, not the change: see
"Multi-step MPC" below. ``objective="auto"`` (default) is ``labels`` for H=1 and ``levels`` for
H>1, so the paper's H=1 behaviour is unchanged.

**Horizons with the label objective** (``objective="labels"``, the first multi-step MPC of this
project, kept for comparison). ``horizon=1`` is the paper's greedy choice. ``horizon=H>1``
searches action sequences: a :class:`~framework.learning.transition_model.TransitionModel`
predicts the state each action leads to, step ``d`` is discounted by ``discount**d``, and a
beam search keeps the ``beam_width`` best partial sequences at each depth. All candidates of
one depth are scored in a single batched model call, so H=3 with the default beam of 4 costs
14 + 56 + 56 predicted rows instead of the 2,744 sequences (3,010 rows) of full enumeration.
With the default LightGBM model on 30 held-out states, H=3 chose the exhaustive search's first
action with beam 2 / 4 / 6 / 8 in 63 / 83 / 93 / 93% of the states, losing 0.08 / 0.005 /
0.0002 / 0.0002 of plan value, in 10 / 17 / 25 / 26 ms (exhaustive: 280 ms).
``beam_width=None`` enumerates exhaustively (:func:`plan`, used by the tests to check the beam).
This objective has two structural faults, measured in ``docs/models.md``: a label judges the
*change* from the previous round, so a sum of labels around a cycle is not zero (leaving the
preferred state costs "neutral", coming back earns "good": away-and-back detours look valuable),
and the transition model's dense point predictions of the user's shares are fed to a classifier
trained on sparse observed (top-3) shares. ``hold_user=True`` keeps the user's columns as
observed (only the robot's change): the detours remain, which shows that the objective causes
them.

**Multi-step MPC** (``objective="levels"``). The state splits into the robot part (the 324
expressive states of a gaze strategy, deterministic under the actions:
:class:`~framework.learning.transition_model.RobotSpace`) and the user part. A
:class:`~framework.learning.transition_model.LevelModel` predicts, for every robot state ``s`` the robot
may be in during the next round and whether it just changed, the user's expected emotion and
gaze shares; Eq. 1's weights times them is the predicted *level* ``L(s, changed)``. The user's
observation is held (it is not predicted forward, so no point prediction is fed to any model;
the level model is linear in the user's columns, so holding them shifts every plan alike).
A plan ``a_0 .. a_{H-1}`` from robot state ``s_0`` is worth

    J = sum_{d<H} discount^d [L'(s_{d+1}, changed_d) - change_cost * changed_d]
        + discount^H * L(s_H, unchanged) * sum_{k<R-H} discount^k,
    L'(s, changed) = min(L(s, changed), L(s, unchanged))

where ``R`` is the number of decisions left in the talk (``DecisionContext.rounds_left``, or
``talk_rounds`` minus the round; the horizon is clipped to ``R``) and the last term is the
terminal value of staying in ``s_H`` for the rest of the talk (unknown ``R``: an infinite
discounted stay, none with ``discount=1``). Levels, not changes, are summed, and a change may
cost but never pays (``L'``), so a cycle of states earns at most the levels of the states it
visits - never more than staying in the best of them: no positive cycles, for any learned
table. ``change_cost`` (default 0.01 per change of expressive state, in units of
Eq. 1) breaks ties towards fewer changes; ``risk`` (default 0) plans on ``L - risk * sd(L)``
with the level's standard deviation from the ridge posterior, i.e. it avoids robot states the
data say little about. The search is exact dynamic programming over robot states x depth
(324 x 14 x H table look-ups: microseconds, whatever H), so the greedy sequence, and every
other, is among the candidates; :func:`plan_levels_exhaustive` enumerates all 14^H
sequences as a reference. With ``levels`` the user model (the classifier) still predicts every
candidate's reaction for the transcript (one batched call), but the choice is the plan's.

**Compiled LightGBM** (``compiled``): LightGBM models can be scored by the same trees compiled
to machine code with lleaves (:mod:`framework.learning.user_models.compiled`; the same probabilities bit
for bit, ~2x faster). ``"auto"`` (default) uses the compiled version when the compiled-model
cache has it and, for a model loaded from a file, starts compiling it in the background (a
separate low-priority process, ``hri compile-model``) so that later runs use it; ``"always"``
compiles now if needed (blocking; also every adapted model); ``"never"`` keeps LightGBM's own
predict. Models other than LightGBM are unaffected.

``decide`` never suspends: it is pure computation, so :func:`framework.decision.module.decide_now`
drives it without an event loop. The :class:`~framework.decision.module.Decision` carries every
candidate's score and predicted label probabilities (shown in the transcript) and, for H>1,
the planned sequence.

**Adaptation** (``adapt=True``): feedback samples are collected during a talk; ``end_talk``
builds the adapted model (:mod:`framework.learning.adaptation`) through ``clock.run_blocking`` (in a
worker thread under a wall clock, inline and deterministic in virtual time) and the next talk
starts with it.
"""

from __future__ import annotations

import copy
import itertools
import logging
import numbers
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol, TypeVar, cast

import numpy as np

import framework.learning.adaptation as adaptation
from framework.core.bus import EventBus
from framework.core.clock import Clock
from framework.core.errors import ConfigError
from framework.core.events import ModelAdapted
from framework.core.registry import MPC_COSTS_GROUP, Plugin, Registry
from framework.core.reporter import SILENT, Reporter
from framework.decision.module import (
    Decision,
    DecisionContext,
    DecisionModule,
    Feedback,
    register_decision_module,
)
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.interaction.features import LABELS, N_STATE, candidate_matrix, decode_state
from framework.interaction.reward import PAPER_REWARD, RewardFunction, reward_function
from framework.learning.adaptation import AdaptationConfig, Adapter
from framework.learning.dataset import HEADER, Dataset, read_dataset
from framework.learning.transition_model import (
    ROBOT_COLS,
    SHARE_COLS,
    LevelModel,
    RobotSpace,
    TransitionModel,
    apply_robot_actions,
    robot_space,
)
from framework.learning.user_models import UserModel, load_model
from framework.learning.user_models.base import checked_proba
from framework.learning.user_models.compiled import CompiledLightGBM, compile_in_background, lleaves_available

log = logging.getLogger(__name__)

CostFunction = Callable[[np.ndarray, np.ndarray, "np.ndarray | None", RewardFunction], np.ndarray]
DEFAULT_LABEL_VALUES: dict[str, float] = {"bad": -1.0, "neutral": 0.0, "good": 1.0}


class Predictor(Protocol):
    """What the search needs of a model: label probabilities in ``LABELS`` order."""

    def predict_proba(self, X: Any) -> np.ndarray: ...


COMPILED_MODES = ("auto", "always", "never")
OBJECTIVES = ("auto", "labels", "levels")
#: Default cost per change of the robot's expressive state in the ``levels`` objective (Eq.-1
#: units; the levels of the robot states differ by 0.1-2 in the shipped personas): a tie-breaker.
DEFAULT_CHANGE_COST = 0.01


class Cost(Plugin):
    """A built-in or plug-in MPC cost function (``@register_cost_function``, entry point group
    ``adaptive_hri.mpc_costs``): its options are its constructor's keyword defaults, bound by
    :meth:`Registry.build <framework.core.registry.Registry.build>` from the MPC's
    ``cost_options``; calling it scores rows (higher is better)."""

    #: Whether it scores the transition model's predicted next states (``next_states``).
    needs_transition: ClassVar[bool] = False

    def __call__(
        self, proba: np.ndarray, states: np.ndarray, next_states: np.ndarray | None, reward: RewardFunction
    ) -> np.ndarray:
        raise NotImplementedError


#: The MPC's cost functions by name (a plug-in kind: entry point group ``adaptive_hri.mpc_costs``).
COST_FUNCTIONS: Registry[Callable[..., CostFunction]] = Registry("MPC cost function", MPC_COSTS_GROUP)
CF = TypeVar("CF", bound=type[Cost])


def register_cost_function(cls: CF) -> CF:
    """Class decorator: make an MPC cost function available by its ``name``."""
    return COST_FUNCTIONS.register_class(cls)


@register_cost_function
class QualityCost(Cost):
    """Expected quality ``sum_k p_k v_k`` of the predicted reaction; ``label_values`` changes
    some of the values (bad -1, neutral 0, good 1)."""

    name = "quality"

    def __init__(self, label_values: Mapping[str, float] | None = None) -> None:
        values = dict(DEFAULT_LABEL_VALUES)
        if label_values is not None:
            if not isinstance(label_values, Mapping):
                raise ConfigError(f"option 'label_values' must be a mapping (got {label_values!r})")
            unknown = sorted(set(label_values) - set(LABELS))
            if unknown:
                raise ConfigError(
                    f"option 'label_values' has unknown labels {unknown} (the labels: {', '.join(LABELS)})"
                )
            for lab, v in label_values.items():
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ConfigError(f"option 'label_values': {lab!r} must be a number (got {v!r})")
            values.update(label_values)
        self.label_values = label_values
        self.values = tuple(float(values[lab]) for lab in LABELS)

    def __call__(
        self, proba: np.ndarray, states: np.ndarray, next_states: np.ndarray | None, reward: RewardFunction
    ) -> np.ndarray:
        return np.asarray(proba @ np.asarray(self.values))


@register_cost_function
class ProbabilityCost(Cost):
    """Probability of one label (``good`` by default)."""

    name = "p_good"

    def __init__(self, label: str = "good") -> None:
        if label not in LABELS:
            raise ConfigError(f"option 'label' must be one of {', '.join(LABELS)} (got {label!r})")
        self.label = label

    def __call__(
        self, proba: np.ndarray, states: np.ndarray, next_states: np.ndarray | None, reward: RewardFunction
    ) -> np.ndarray:
        return np.asarray(proba[:, LABELS.index(self.label)])


@register_cost_function
class RewardCost(Cost):
    """Predicted Eq.-1 reward of the change to the transition model's predicted state."""

    name = "reward"
    needs_transition = True

    def __call__(
        self, proba: np.ndarray, states: np.ndarray, next_states: np.ndarray | None, reward: RewardFunction
    ) -> np.ndarray:
        if next_states is None:
            raise ConfigError("the 'reward' cost needs a transition model")
        return np.asarray(reward.from_vectors(states[:, SHARE_COLS], next_states[:, SHARE_COLS]))


def make_cost(cost: str | CostFunction, options: Mapping[str, Any] | None = None) -> CostFunction:
    """The cost function ``cost`` names, built with ``options`` by the registry (a callable is
    used as it is, and takes no options)."""
    if callable(cost):
        if options:
            raise ConfigError("option 'cost_options' applies to a named cost function, not a callable")
        return cost
    if not isinstance(cost, str):
        raise ConfigError(f"option 'cost' must be a cost function's name or a callable (got {cost!r})")
    built: CostFunction = COST_FUNCTIONS.build(cost, options)
    return built


@dataclass(frozen=True)
class Plan:
    """Result of a search: the best sequence and what was predicted on the way."""

    sequence: tuple[int, ...]
    value: float
    first_scores: np.ndarray  # per candidate: best value of a kept sequence starting with it
    first_proba: np.ndarray  # (k, 3): depth-1 predicted label probabilities
    rows_scored: int
    model_calls: int


def plan(
    model: UserModel | Predictor,
    state: np.ndarray,
    candidates: Sequence[str],
    *,
    horizon: int = 1,
    cost: CostFunction | None = None,
    reward: RewardFunction = PAPER_REWARD,
    transition: TransitionModel | None = None,
    discount: float = 0.9,
    beam_width: int | None = 4,
    hold_user: bool = False,
) -> Plan:
    """Search action sequences of length ``horizon`` by the summed step costs of the predicted
    reaction labels (the ``labels`` objective; beam search, exhaustive if ``beam_width`` is
    None). Every depth is one batched ``predict_proba`` call over all expansions.
    ``hold_user``: the next state keeps the user's observed columns and changes only the
    robot's (no transition model needed for H>1)."""
    cost = cost or QualityCost()
    k = len(candidates)
    if k == 0:
        raise ConfigError("no candidate actions to choose from")
    cand_idx = np.array([ADAPTIVE_ACTIONS.index(a) for a in candidates], dtype=np.int64)
    needs_next = bool(getattr(cost, "needs_transition", False))
    if (needs_next or (horizon > 1 and not hold_user)) and transition is None:
        raise ConfigError("an MPC horizon above 1 (or the 'reward' cost) needs a transition model")
    states = np.asarray(state, dtype=np.float64).reshape(1, N_STATE)
    seqs = np.zeros((1, 0), dtype=np.int64)  # candidate positions, not action indices
    values = np.zeros(1)
    first_proba = np.zeros((k, len(LABELS)))
    rows, calls = 0, 0
    for depth in range(horizon):
        b = states.shape[0]
        rep_states = np.repeat(states, k, axis=0)  # (b*k, 37)
        acts = np.tile(cand_idx, b)  # (b*k,)
        X = np.hstack([rep_states, acts[:, None].astype(np.float64)])  # the candidate matrix
        proba = checked_proba(
            model.predict_proba(X),
            X.shape[0],  # ONE call per depth
            getattr(model, "name", "user model"),
        )
        rows += X.shape[0]
        calls += 1
        last = depth == horizon - 1
        if hold_user and not last:
            held = rep_states.copy()
            held[:, ROBOT_COLS] = apply_robot_actions(rep_states, acts)
        nxt = (
            transition.predict(rep_states, acts)
            if (transition is not None and (not last or needs_next))
            else None
        )
        step = cost(proba, rep_states, nxt, reward)
        if hold_user and not last:
            nxt = held
        values = np.repeat(values, k) + (discount**depth) * step
        seqs = np.hstack([np.repeat(seqs, k, axis=0), np.tile(np.arange(k), b)[:, None]])
        if depth == 0:
            first_proba = proba
        if not last:
            assert nxt is not None
            states = nxt
            if beam_width is not None and len(values) > beam_width:
                keep = np.sort(np.argsort(-values, kind="stable")[:beam_width])
                states, seqs, values = states[keep], seqs[keep], values[keep]
    best = int(np.argmax(values))
    first_scores = np.full(k, -np.inf)
    np.maximum.at(first_scores, seqs[:, 0], values)
    if horizon > 1:  # first actions pruned from the beam keep their immediate score
        immediate = cost(
            first_proba,
            np.repeat(np.asarray(state).reshape(1, -1), k, axis=0),
            transition.predict(np.repeat(np.asarray(state).reshape(1, -1), k, axis=0), cand_idx)
            if needs_next and transition
            else None,
            reward,
        )
        first_scores = np.where(np.isfinite(first_scores), first_scores, immediate)
    return Plan(
        tuple(int(cand_idx[i]) for i in seqs[best]),
        float(values[best]),
        first_scores,
        first_proba,
        rows,
        calls,
    )


def _effective(horizon: int, rounds_left: int | None) -> tuple[int, float | None]:
    """(horizon clipped to the decisions left, rounds after the horizon; None when unknown)."""
    if rounds_left is None:
        return horizon, None
    if rounds_left < 1:
        raise ConfigError(f"rounds_left must be at least 1 (got {rounds_left})")
    h = min(horizon, int(rounds_left))
    return h, float(int(rounds_left) - h)


def terminal_weight(tail: float | None, discount: float) -> float:
    """``sum_{k<tail} discount^k``: the weight of staying in the last planned state for the
    ``tail`` rounds after the horizon (unknown tail: an infinite discounted stay, 0 if
    ``discount`` is 1)."""
    if tail is None:
        return 0.0 if discount >= 1.0 else 1.0 / (1.0 - discount)
    if discount >= 1.0:
        return tail
    out: float = (1.0 - discount**tail) / (1.0 - discount)
    return out


def change_never_pays(levels: np.ndarray) -> np.ndarray:
    """The levels a plan is scored with: a change may cost (``L(s, changed) < L(s, unchanged)``,
    e.g. a person who dislikes changes) but never earn more than being in the state without
    one. This is what rules out positive cycles for *any* learned table: every step earns at
    most ``L(s_next, unchanged)``, so a plan from the best state earns at most what staying
    there earns (a learned bonus for changing, e.g. a linear model's reading of an idle penalty,
    would otherwise pay for away-and-back detours)."""
    out = np.array(levels, dtype=np.float64, copy=True)
    out[:, 1] = np.minimum(out[:, 1], out[:, 0])
    return out


def _step_table(
    levels: np.ndarray, space: RobotSpace, cand_idx: np.ndarray, change_cost: float
) -> tuple[np.ndarray, np.ndarray]:
    """(next states (n, k), step values (n, k)) of every candidate in every robot state."""
    nxt = space.next[:, cand_idx]
    changed = space.changed[:, cand_idx]
    step = change_never_pays(levels)[nxt, changed.astype(np.int64)] - change_cost * changed
    return nxt, step


def plan_levels(
    levels: np.ndarray,
    space: RobotSpace,
    start: int,
    candidates: Sequence[str],
    *,
    horizon: int = 1,
    rounds_left: int | None = None,
    discount: float = 0.9,
    change_cost: float = DEFAULT_CHANGE_COST,
) -> Plan:
    """The best plan under the ``levels`` objective by exact dynamic programming (module docs).

    ``levels`` is (n_states, 2): the predicted level of the next observation when the robot is
    in state ``s`` during the next round, unchanged (``[:, 0]``) or just changed (``[:, 1]``;
    capped at ``[:, 0]``, :func:`change_never_pays`).
    Backward recursion over depth: ``W_H(s) = terminal_weight * L(s, unchanged)``,
    ``W_d(s) = max_a [step(s, a) + discount * W_{d+1}(next(s, a))]``; the first action maximises
    the depth-0 Q-value (ties: the first candidate in order, so ``nothing`` before a change).
    ``first_scores`` are the Q-values of every candidate at the start state.
    """
    k = len(candidates)
    if k == 0:
        raise ConfigError("no candidate actions to choose from")
    cand_idx = np.array([ADAPTIVE_ACTIONS.index(a) for a in candidates], dtype=np.int64)
    h, tail = _effective(horizon, rounds_left)
    nxt, step = _step_table(np.asarray(levels, dtype=np.float64), space, cand_idx, change_cost)
    values = [np.asarray(levels[:, 0], dtype=np.float64) * terminal_weight(tail, discount)]
    for _ in range(h - 1):  # W_{H-1} .. W_1; W_0 is only needed at the start state
        values.append((step + discount * values[-1][nxt]).max(axis=1))
    values.reverse()  # values[d] = W_{d+1}
    seq: list[int] = []
    s = int(start)
    first_scores = step[s] + discount * values[0][nxt[s]]
    for d in range(h):
        q = step[s] + discount * values[d][nxt[s]]
        j = int(np.argmax(q))
        seq.append(j)
        s = int(nxt[s, j])
    value = float(first_scores[seq[0]])
    return Plan(tuple(int(cand_idx[j]) for j in seq), value, first_scores, np.zeros((k, len(LABELS))), 0, 0)


def plan_levels_exhaustive(
    levels: np.ndarray,
    space: RobotSpace,
    start: int,
    candidates: Sequence[str],
    *,
    horizon: int = 1,
    rounds_left: int | None = None,
    discount: float = 0.9,
    change_cost: float = DEFAULT_CHANGE_COST,
) -> Plan:
    """:func:`plan_levels` by enumerating all ``k^H`` sequences (a reference for tests; the
    first maximum in lexicographic candidate order wins, as in the DP)."""
    cand_idx = np.array([ADAPTIVE_ACTIONS.index(a) for a in candidates], dtype=np.int64)
    h, tail = _effective(horizon, rounds_left)
    nxt, step = _step_table(np.asarray(levels, dtype=np.float64), space, cand_idx, change_cost)
    term = np.asarray(levels[:, 0], dtype=np.float64) * terminal_weight(tail, discount)
    first = np.full(len(candidates), -np.inf)
    best: tuple[tuple[int, ...], float] | None = None
    for seq in itertools.product(range(len(candidates)), repeat=h):
        s, v = int(start), 0.0
        for d, j in enumerate(seq):
            v += discount**d * float(step[s, j])
            s = int(nxt[s, j])
        v += discount**h * float(term[s])
        first[seq[0]] = max(first[seq[0]], v)
        if best is None or v > best[1] + 1e-12:
            best = (seq, v)
    assert best is not None
    return Plan(
        tuple(int(cand_idx[j]) for j in best[0]),
        best[1],
        first,
        np.zeros((len(candidates), len(LABELS))),
        0,
        0,
    )


def plan_value(
    levels: np.ndarray,
    space: RobotSpace,
    start: int,
    sequence: Sequence[str],
    *,
    rounds_left: int | None = None,
    discount: float = 0.9,
    change_cost: float = DEFAULT_CHANGE_COST,
) -> float:
    """The ``levels`` objective of one given action sequence (its length is the horizon)."""
    h, tail = _effective(len(sequence), rounds_left)
    levels = change_never_pays(levels)
    s, v = int(start), 0.0
    for d, a in enumerate(sequence[:h]):
        ai = ADAPTIVE_ACTIONS.index(a)
        t, ch = int(space.next[s, ai]), bool(space.changed[s, ai])
        v += discount**d * (float(levels[t, int(ch)]) - change_cost * ch)
        s = t
    return v + discount**h * float(levels[s, 0]) * terminal_weight(tail, discount)


def context_from_state(
    state: np.ndarray, *, round: int = 0, talk: int = 0, candidates: tuple[str, ...] = ADAPTIVE_ACTIONS
) -> DecisionContext:
    """A decision context whose ``state`` is the given 37-column row (e.g. a dataset sample's
    "before" part): for benchmarks and offline evaluation of decision modules."""
    observation, robot = decode_state(state)
    return DecisionContext(observation, robot, candidates=candidates, talk=talk, round=round)


def _is_dataset(path: Path) -> bool:
    """Whether the dataset a model file's metadata names is a regular file that starts with the
    dataset header. A model file is input too: its metadata must not make the MPC read (and an
    error message echo) some other file; such a path is ignored with a warning."""
    expected = (",".join(HEADER) + "\n").encode("ascii")
    try:
        if not path.is_file():
            return False
        with path.open("rb") as fh:
            head = fh.read(len(expected))
    except OSError:
        return False
    if head != expected and head != expected[:-1] + b"\r":
        log.warning(
            "the model file names %s as its dataset, which is not a dataset file: adapting "
            "without its base samples",
            path,
        )
        return False
    return True


def _number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def label_from_reward(reward: float, threshold: float) -> str:
    """The reaction label implied by an Eq.-1 reward (used where no judge labels exist)."""
    if reward > threshold:
        return "good"
    if reward < -threshold:
        return "bad"
    return "neutral"


@register_decision_module
class MPCDecision(DecisionModule):
    """Model predictive control over a learned user model (see module docs).

    ``model``: a model file path, a fitted :class:`UserModel`, or a function returning a model
    file, called in :meth:`setup` (a run passes its default model this way: the cached LightGBM
    model, built on first use). ``reward``: the reward it plans with (a
    :class:`RewardFunction` or a mapping ``{"alpha": {...}, "beta": {...}}`` of per-user
    coefficients; see the module docs: the run's reward is not changed by it). ``cost`` and
    ``cost_options``: the cost function and its options (module docs). ``reporter``: where
    its notices go (the background compile), provided by the run. ``adapt_strategy`` /
    ``adapt_options``: see :mod:`framework.learning.adaptation`.
    ``trust``: also load a pickled model file (it can run arbitrary code: only for files you
    made). ``compiled``:
    ``"auto"``, ``"always"`` or ``"never"`` (see module docs; never changes results).
    ``objective``: ``"auto"`` (``labels`` at H=1, ``levels`` above), ``"labels"`` or
    ``"levels"``; ``change_cost``, ``risk``, ``talk_rounds`` (decisions per talk, used when the
    context does not say how many are left) and ``level_model`` (a fitted
    :class:`~framework.learning.transition_model.LevelModel`; else the model file's, else fitted on the
    base dataset) belong to ``levels``. With adaptation the level model is refitted between
    talks too (the person's samples weight 1, the base samples the adapter's base weight).
    """

    name = "mpc"

    def __init__(
        self,
        model: str | Path | UserModel | Callable[[], str | Path] | None = None,
        horizon: int = 1,
        adapt: bool = False,
        seed: int = 0,
        reward: RewardFunction | dict[str, Any] | None = None,
        base_dataset: str | Path | Dataset | None = None,
        cost: str | CostFunction = "quality",
        cost_options: dict[str, Any] | None = None,
        discount: float = 0.9,
        beam_width: int | None = 4,
        transition: TransitionModel | None = None,
        adapt_strategy: str = "retrain",
        adapt_options: dict[str, Any] | None = None,
        reward_label_threshold: float = 0.5,
        trust: bool = False,
        bus: EventBus | None = None,
        clock: Clock | None = None,
        person: str = "",
        compiled: str = "auto",
        objective: str = "auto",
        change_cost: float = DEFAULT_CHANGE_COST,
        risk: float = 0.0,
        talk_rounds: int | None = None,
        level_model: LevelModel | None = None,
        reporter: Reporter = SILENT,
    ) -> None:
        self.model = model
        self.horizon = horizon
        self.adapt = adapt
        self.seed = seed
        self.reward = reward
        self.base_dataset = base_dataset
        self.cost = cost
        self.cost_options = cost_options
        self.discount = discount
        self.beam_width = beam_width
        self.transition = transition
        self.adapt_strategy = adapt_strategy
        self.adapt_options = adapt_options
        self.reward_label_threshold = reward_label_threshold
        self.trust = trust
        self.bus = bus
        self.clock = clock
        self.person = person
        self.compiled = compiled
        self.objective = objective
        self.change_cost = change_cost
        self.risk = risk
        self.talk_rounds = talk_rounds
        self.level_model = level_model
        self.reporter = reporter
        # Every option is checked here, once: built by the registry, a bad value is one line
        # "decision module 'mpc': option 'horizon' must be ..." before the run starts.
        self._check_options()
        self._objective = ("labels" if horizon == 1 else "levels") if objective == "auto" else objective
        self._cost = make_cost(cost, cost_options)
        self._reward = self._make_reward()
        self._ready = False
        self._notices: list[str] = []

    def _check_options(self) -> None:
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, int):
            raise ConfigError(f"option 'horizon' must be an integer (got {h!r})")
        if h < 1:
            raise ConfigError(f"option 'horizon' must be at least 1 (got {h!r})")
        if not _number(self.discount) or not 0.0 < self.discount <= 1.0:
            raise ConfigError(f"option 'discount' must be in (0, 1] (got {self.discount!r})")
        beam = self.beam_width
        if beam is not None and (isinstance(beam, bool) or not isinstance(beam, int) or beam < 1):
            raise ConfigError(
                f"option 'beam_width' must be an integer of at least 1, or None to search "
                f"exhaustively (got {beam!r})"
            )
        for name, value, choices in (
            ("compiled", self.compiled, COMPILED_MODES),
            ("objective", self.objective, OBJECTIVES),
        ):
            if value not in choices:
                raise ConfigError(f"option {name!r} must be one of {', '.join(choices)} (got {value!r})")
        for name, number in (("change_cost", self.change_cost), ("risk", self.risk)):
            if not _number(number) or number < 0:
                raise ConfigError(f"option {name!r} must be a number >= 0 (got {number!r})")
        rounds = self.talk_rounds
        if rounds is not None and (isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1):
            raise ConfigError(f"option 'talk_rounds' must be an integer of at least 1 (got {rounds!r})")

    # -- setup -------------------------------------------------------------------------
    async def setup(self) -> None:
        if self._ready:
            return
        if self.clock is not None:
            await self.clock.run_blocking(self.prepare)
        else:
            self.prepare()
        notices, self._notices = self._notices, []
        for notice in notices:  # the terminal's, not the event log's: a run's log is its seed's alone
            self.reporter.message(notice)

    def prepare(self) -> None:
        """Load (or build) the model, the transition model and the adapter (blocking)."""
        if self._ready:
            return
        meta: dict[str, Any] = {}
        model_path: Path | None = None
        if isinstance(self.model, UserModel):
            if not hasattr(self.model, "n_features_in_"):
                raise ConfigError("MPC: the user model passed in is not fitted")
            self._model: UserModel = self.model
        else:
            path = self.model
            if callable(path):
                path = path()  # a model provider (the run's default model, built on first use)
            if path is None:
                raise ConfigError(
                    "MPC needs a user model: a model file, a fitted UserModel, or a "
                    "function that returns a model file"
                )
            loaded = load_model(path, trust=self.trust)
            self._model, meta = loaded.model, loaded.metadata
            model_path = Path(path)
        self._model_meta = meta
        self._predictor: UserModel | Predictor = self._scorer(self._model, model_path)
        self._base: Dataset | None = self._load_base(meta)
        self._transition = self.transition
        self._level: LevelModel | None = None
        if self._objective == "levels":
            self._level = self._load_level(meta)
        needs = (self.horizon > 1 and self._objective == "labels") or bool(
            getattr(self._cost, "needs_transition", False)
        )
        if self._transition is None and needs:
            if meta.get("transition"):
                self._transition = TransitionModel.from_dict(meta["transition"], str(self.model))
            elif self._base is not None:
                self._transition = TransitionModel().fit(self._base)
            else:
                raise ConfigError(
                    "MPC horizon > 1 (or the 'reward' cost) needs a transition model: "
                    "use a model file trained with 'hri train', or pass base_dataset"
                )
        self._adapter = None
        if self.adapt:
            opts = dict(self.adapt_options or {})
            opts.setdefault("strategy", self.adapt_strategy)
            if self._base is None:
                log.warning("MPC adaptation without a base dataset: retraining on the person's samples only")
            self._adapter = Adapter(
                self._model, self._base, AdaptationConfig.from_options(opts), seed=self.seed
            )
        self._talk_rewards: list[float] = []
        self.rewards_per_talk: list[list[float]] = []
        self._person_rows: list[np.ndarray] = []
        self._ready = True

    def _load_level(self, meta: dict[str, Any]) -> LevelModel:
        if self.level_model is not None:
            if self.level_model.coef_ is None:
                raise ConfigError("MPC: the level model passed in is not fitted")
            return self.level_model
        if meta.get("level"):
            return LevelModel.from_dict(meta["level"], str(self.model))
        if (
            self._base is None
            and self.base_dataset is None
            and meta.get("dataset")
            and Path(meta["dataset"]).is_file()
        ):
            self._base = read_dataset(meta["dataset"])
        if self._base is not None:
            return LevelModel().fit(self._base)
        raise ConfigError(
            "MPC objective 'levels' needs a level model: use a model file trained with "
            "'hri train', or pass base_dataset or level_model"
        )

    def _make_reward(self) -> RewardFunction:
        try:
            return reward_function(self.reward)
        except ConfigError as exc:
            raise ConfigError(f"option 'reward': {exc}") from None

    def _load_base(self, meta: dict[str, Any]) -> Dataset | None:
        src = self.base_dataset
        if isinstance(src, Dataset):
            return src
        if src is None:
            recorded = meta.get("dataset")
            if self.adapt and isinstance(recorded, str) and recorded and _is_dataset(Path(recorded)):
                src = recorded
            else:
                return None
        return read_dataset(src)

    def _scorer(self, model: UserModel, path: Path | None = None) -> UserModel | Predictor:
        """What scores the candidates: the compiled LightGBM when wanted and available, else
        the model itself (see ``compiled`` in the module docs)."""
        if self.compiled == "never":
            return model
        optimistic = getattr(adaptation, "OptimisticModel", None)
        if (
            optimistic is not None
            and isinstance(model, optimistic)
            and getattr(model.model, "booster_", None) is not None
        ):
            inner = self._scorer(model.model, path)  # an adapted LightGBM, made optimistic
            if inner is model.model:
                return cast("UserModel", model)
            wrapper: UserModel = copy.copy(model)  # shares the adapter's live try counts
            wrapper.model = inner
            return wrapper
        if getattr(model, "booster_", None) is None:
            return model
        if not lleaves_available():
            if self.compiled == "always":
                log.warning("MPC compiled='always' but lleaves is not importable: using LightGBM")
            return model
        compiled = CompiledLightGBM.for_model(model, compile=self.compiled == "always")
        if compiled is not None:
            log.info("MPC scores with %s", compiled.describe())
            return compiled
        if path is not None:
            log_path = compile_in_background(path)
            if log_path is not None:  # reported when setup() is done (this may run in a thread)
                self._notices.append(
                    "compiling the model's trees with lleaves in the background (lowest priority, one "
                    f"core) for faster decisions from the next run on; its log: {log_path}"
                )
        return model

    @property
    def predictor(self) -> UserModel | Predictor:
        """What scores candidates now (the user model or its compiled version)."""
        self.prepare()
        return self._predictor

    @property
    def user_model(self) -> UserModel:
        """The model used for the next decision (the adapted one after adaptation)."""
        self.prepare()
        return self._model

    # -- Algorithm 1 -----------------------------------------------------------------------
    def adaptive_decision(self, context: DecisionContext) -> np.ndarray:
        """Predicted label probabilities (k x 3) for every candidate, in one batched call."""
        self.prepare()
        return self._predictor.predict_proba(candidate_matrix(context.state, context.candidates))

    def rounds_left(self, context: DecisionContext) -> int | None:
        """Decisions left in the talk including this one (None: unknown)."""
        if context.rounds_left is not None:
            return max(1, int(context.rounds_left))
        if self.talk_rounds is not None:
            return max(1, int(self.talk_rounds) - int(context.round) + 1)
        return None

    def level_table(self, context: DecisionContext) -> np.ndarray:
        """(324, 2) planned levels of the robot states of the context's gaze strategy (with the
        ``risk`` penalty applied)."""
        self.prepare()
        assert self._level is not None
        strategy = context.robot_state.gaze_strategy
        weights = self._reward.weights
        table = self._level.level_table(context.state, weights, strategy)
        if self.risk:
            table = table - float(self.risk) * self._level.sd_table(weights, strategy)
        return table

    def _best_by_levels(self, context: DecisionContext) -> Decision:
        space = robot_space(context.robot_state.gaze_strategy)
        left = self.rounds_left(context)
        result = plan_levels(
            self.level_table(context),
            space,
            space.index(context.robot_state),
            context.candidates,
            horizon=self.horizon,
            rounds_left=left,
            discount=self.discount,
            change_cost=float(self.change_cost),
        )
        cands = list(context.candidates)
        proba = self._predictor.predict_proba(candidate_matrix(context.state, context.candidates))
        action = ADAPTIVE_ACTIONS[result.sequence[0]]
        scores = {a: round(float(v), 6) for a, v in zip(cands, result.first_scores, strict=True)}
        predicted = {
            a: {lab: round(float(p), 6) for lab, p in zip(LABELS, row, strict=True)}
            for a, row in zip(cands, proba, strict=True)
        }
        planned = tuple(ADAPTIVE_ACTIONS[i] for i in result.sequence)
        reason = (
            f"MPC H={self.horizon} (levels, {self._model.name}, discount {self.discount}, change "
            f"cost {self.change_cost}{f', risk {self.risk}' if self.risk else ''}"
            f"{f', {left} rounds left' if left is not None else ''}): plan "
            f"{' > '.join(planned)} value {result.value:+.3f}"
        )
        return Decision(action=action, scores=scores, predicted=predicted, reason=reason, plan=planned)

    def get_best_action(self, context: DecisionContext) -> Decision:
        """Search (greedy for H=1, beam for H>1, dynamic programming for the ``levels``
        objective) and return the best action with all scores."""
        self.prepare()
        if self._objective == "levels":
            return self._best_by_levels(context)
        result = plan(
            self._predictor,
            context.state,
            context.candidates,
            horizon=self.horizon,
            cost=self._cost,
            reward=self._reward,
            transition=self._transition,
            discount=self.discount,
            beam_width=self.beam_width,
        )
        cands = list(context.candidates)
        action = ADAPTIVE_ACTIONS[result.sequence[0]]
        scores = {a: round(float(s), 6) for a, s in zip(cands, result.first_scores, strict=True)}
        predicted = {
            a: {lab: round(float(p), 6) for lab, p in zip(LABELS, row, strict=True)}
            for a, row in zip(cands, result.first_proba, strict=True)
        }
        planned = tuple(ADAPTIVE_ACTIONS[i] for i in result.sequence)
        cost_name = self.cost if isinstance(self.cost, str) else getattr(self.cost, "__name__", "custom")
        if self.horizon == 1:
            reason = f"MPC H=1 ({self._model.name}, cost {cost_name}): best predicted {action}"
        else:
            reason = (
                f"MPC H={self.horizon} ({self._model.name}, cost {cost_name}, beam "
                f"{self.beam_width}, discount {self.discount}): plan {' > '.join(planned)} "
                f"value {result.value:+.3f} ({result.rows_scored} rows in "
                f"{result.model_calls} calls)"
            )
        return Decision(
            action=action,
            scores=scores,
            predicted=predicted,
            reason=reason,
            plan=planned if self.horizon > 1 else (),
        )

    async def decide(self, context: DecisionContext) -> Decision:  # never suspends
        return self.get_best_action(context)

    def apply_user_feedback(self, feedback: Feedback) -> float:
        """The paper's ``apply_user_feedback``: keeps the outcome (its reward of Eq. 1, computed
        once by the run, and its label, or the label the reward implies) for adaptation."""
        self.prepare()
        reward = float(feedback.reward)
        self._talk_rewards.append(reward)
        if self._adapter is not None:
            label = feedback.label or label_from_reward(reward, self.reward_label_threshold)
            row = feedback.sample
            self._adapter.add(row[: N_STATE + 1], [label])
            if self._level is not None:
                self._person_rows.append(row)
        return reward

    async def feedback(self, feedback: Feedback) -> None:
        self.apply_user_feedback(feedback)

    def adapt_now(self, talk: int) -> UserModel:
        """Blocking: build the adapted model after ``talk`` and use it from now on."""
        self.prepare()
        if self._adapter is not None:
            self._model = self._adapter.adapt(talk)
            self._predictor = self._scorer(self._model) if self.compiled == "always" else self._model
            if self._level is not None and self._person_rows:
                self._level = self._adapted_level()
        return self._model

    def _adapted_level(self) -> LevelModel:
        """The level model refitted on the person's samples (weight ``new_weight``) and the base
        dataset (each row ``base_weight * base_samples / n_base``: in expectation the adapter's
        bootstrap of the base, without its random draws)."""
        assert self._adapter is not None and self._level is not None
        cfg = self._adapter.config
        rows = np.asarray(self._person_rows)
        A, Y = LevelModel.rows_from_samples(rows[:, :N_STATE], rows[:, N_STATE], rows[:, N_STATE + 1 :])
        w = np.full(len(rows), float(cfg.new_weight))
        if self._base is not None and len(self._base):
            bA, bY = LevelModel.training_rows(self._base)
            bw = np.full(len(bA), float(cfg.base_weight) * min(1.0, cfg.base_samples / len(bA)))
            A, Y, w = np.vstack([A, bA]), np.vstack([Y, bY]), np.concatenate([w, bw])
        return LevelModel(alpha=self._level.alpha).fit_rows(A, Y, w)

    async def end_talk(self, talk: int) -> None:
        self.prepare()
        self.rewards_per_talk.append(self._talk_rewards)
        self._talk_rewards = []
        if self._adapter is None:
            return
        adapter = self._adapter
        added = adapter.n_talk_samples
        t0 = time.perf_counter()
        if self.clock is not None:
            await self.clock.run_blocking(self.adapt_now, talk)
        else:
            self.adapt_now(talk)
        if self.bus is not None:
            base = 0 if self._base is None or len(self._base) == 0 else adapter.config.base_samples
            await self.bus.publish(
                ModelAdapted(
                    talk=talk,
                    module=self.name,
                    strategy=adapter.config.strategy,
                    samples=adapter.n_samples,
                    added=added,
                    base_samples=base,
                    compute_s=round(time.perf_counter() - t0, 3),
                )
            )

    def describe(self) -> dict[str, Any]:
        """What the module runs with (for logs and experiment records)."""
        self.prepare()
        d = {
            "model": self._model.name,
            "horizon": self.horizon,
            "cost": str(self.cost),
            "discount": self.discount,
            "beam_width": self.beam_width,
            "adapt": self.adapt,
            "strategy": self.adapt_strategy if self.adapt else None,
            "model_metadata": {k: v for k, v in self._model_meta.items() if k not in ("transition", "level")},
        }
        if self._objective == "levels":
            d.update(
                objective="levels", change_cost=self.change_cost, risk=self.risk, talk_rounds=self.talk_rounds
            )
        return d

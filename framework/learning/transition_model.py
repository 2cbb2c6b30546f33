"""A learned model of how the user's observed state changes after a robot action.

The MPC's horizons above 1 need to know the state a candidate action leads to, so that the
user model can score the next action in it. :class:`TransitionModel` predicts the 37 state
columns of the next decision point from the current state and the action:

* the **robot's** columns (volume, speech rate, pitch, gesture style, movements, gaze, gaze
  strategy) are not learned: they follow :meth:`framework.interaction.expressive_state.ExpressiveState.apply`;
* the **user's** columns are learned from the dataset: the 13 emotion and gaze shares from each
  sample's "after" columns, and the 7 other user columns (time since the last question,
  questions asked, time since the last event, silence, speech time, triggered events) from the
  "before" part of the same simulation's next round.

The learner is ridge regression over the state, a one-hot action, and the action crossed with
the robot state and with the user's emotion/gaze shares (so "louder" can mean something
different when the robot is already loud, or when the user is already happy). Prediction is
one small matrix product, so a beam of hundreds of candidates costs microseconds. Predicted
shares are clipped to [0, 1] and renormalised to sum to 1 per group (emotions, gaze).

The fitted model is a few thousand numbers; :meth:`to_dict` / :meth:`from_dict` store it as
JSON (``hri train`` puts it in the model file's metadata, so a model file is self-contained).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from framework.core.errors import DatasetError, ModelFileError
from framework.core.events import EMOTIONS, GAZE_DIRECTIONS, GAZE_STRATEGIES
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS, GESTURE_STYLES, LEVELS, ExpressiveState
from framework.interaction.features import ACTION_INDEX, AFTER_NAMES, N_STATE, STATE_NAMES, state_vector
from framework.interaction.observation import RoundObservation
from framework.learning.dataset import Dataset

N_ACTIONS = len(ADAPTIVE_ACTIONS)
EMOTION_COLS = np.array([STATE_NAMES.index(f"emotion_{e}") for e in EMOTIONS])
GAZE_COLS = np.array([STATE_NAMES.index(f"gaze_looking_on_{g}") for g in GAZE_DIRECTIONS])
#: Robot columns: not learned, they follow ExpressiveState.apply.
ROBOT_COLS = np.array(
    [i for i, n in enumerate(STATE_NAMES) if n.startswith(("robot_state_", "robot_gaze_strategy_"))]
)
#: The user's other columns, learned from the next round's "before" part.
OTHER_USER_COLS = np.array(
    [i for i in range(N_STATE) if i not in set(EMOTION_COLS) | set(GAZE_COLS) | set(ROBOT_COLS)]
)
SHARE_COLS = np.concatenate([EMOTION_COLS, GAZE_COLS])
TARGET_COLS = np.concatenate([SHARE_COLS, OTHER_USER_COLS])


def encode_robot(robot: ExpressiveState) -> np.ndarray:
    """The robot columns (in :data:`ROBOT_COLS` order) of an expressive state."""
    out: np.ndarray = state_vector(RoundObservation(), robot)[ROBOT_COLS]
    return out


def _robot_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every robot state (972) by id: its columns, and the id after each action."""
    states = [
        ExpressiveState(
            volume=v, speech_rate=r, pitch=p, gesture_style=g, movements=m, gaze=z, gaze_strategy=st
        )
        for v, r, p, g, m, z, st in itertools.product(
            LEVELS, LEVELS, LEVELS, GESTURE_STYLES, (False, True), (False, True), GAZE_STRATEGIES
        )
    ]
    index = {st: i for i, st in enumerate(states)}
    cols = np.array([encode_robot(st) for st in states])
    nxt = np.array([[index[st.apply(a)] for a in ADAPTIVE_ACTIONS] for st in states], dtype=np.int64)
    # id = mixed-radix number over the one-hot groups (in ROBOT_COLS order)
    radix = np.array([3, 3, 3, 3, 2, 2, 3])
    weights = np.cumprod(np.concatenate([[1], radix[::-1][:-1]]))[::-1]
    return cols, nxt, weights


_TABLES: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def _group_codes(robot_cols: np.ndarray) -> np.ndarray:
    """Per row, the level index of each robot group, in itertools.product order above."""
    names = [STATE_NAMES[c] for c in ROBOT_COLS]

    def idx(prefix: str) -> list[int]:
        return [i for i, n in enumerate(names) if n.startswith(prefix)]

    groups = [
        idx("robot_state_volume_"),
        idx("robot_state_speech_rate_"),
        idx("robot_state_pitch_"),
        idx("robot_state_gesture_"),
    ]
    codes = [np.argmax(robot_cols[:, g], axis=1) for g in groups]
    codes.append((robot_cols[:, names.index("robot_state_movements_on")] > 0.5).astype(np.int64))
    codes.append((robot_cols[:, names.index("robot_state_gaze_on")] > 0.5).astype(np.int64))
    codes.append(np.argmax(robot_cols[:, idx("robot_gaze_strategy_")], axis=1))
    return np.stack(codes, axis=1)


def apply_robot_actions(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The robot columns after each row's action (deterministic, from ExpressiveState.apply)."""
    global _TABLES
    if _TABLES is None:
        _TABLES = _robot_tables()
    cols, nxt, weights = _TABLES
    ids = _group_codes(states[:, ROBOT_COLS]) @ weights
    return np.asarray(cols[nxt[ids, np.asarray(actions, dtype=np.int64)]])


def design_matrix(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Ridge features: 1, state, one-hot action, action x robot columns, action x shares."""
    n = states.shape[0]
    onehot = np.zeros((n, N_ACTIONS))
    onehot[np.arange(n), actions.astype(np.int64)] = 1.0
    cross_robot = (onehot[:, :, None] * states[:, None, ROBOT_COLS]).reshape(n, -1)
    cross_share = (onehot[:, :, None] * states[:, None, SHARE_COLS]).reshape(n, -1)
    return np.hstack([np.ones((n, 1)), states, onehot, cross_robot, cross_share])


def transition_targets(ds: Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(states, actions, targets, groups) for the rows that have a next round in their simulation.

    Targets are :data:`TARGET_COLS` of the next state: the 13 shares from this row's "after"
    columns and the other user columns from the next round's "before" part.
    """
    X = ds.X
    sim = ds.meta["sim_id"]
    rnd = ds.meta["round"]
    order = np.lexsort((rnd, sim))
    Xs, sims, rounds = X[order], sim[order], rnd[order]
    has_next = np.zeros(len(order), dtype=bool)
    has_next[:-1] = (sims[:-1] == sims[1:]) & (rounds[1:] == rounds[:-1] + 1)
    idx = np.nonzero(has_next)[0]
    if len(idx) == 0:
        raise DatasetError(
            "dataset has no consecutive rounds of one simulation; a transition model "
            "needs them (meta_sim_id, meta_round)"
        )
    after_cols = np.array([list(AFTER_NAMES).index(f"after_{STATE_NAMES[c]}") for c in SHARE_COLS])
    shares = Xs[idx][:, ACTION_INDEX + 1 :][:, after_cols]
    others = Xs[idx + 1][:, OTHER_USER_COLS]
    return (Xs[idx, :N_STATE], Xs[idx, ACTION_INDEX], np.hstack([shares, others]), sims[idx])


class TransitionModel:
    """Predicts the next 37-column state from a state and an action (see module docs)."""

    def __init__(self, alpha: float = 1.0) -> None:
        self.alpha = alpha
        self.coef_: np.ndarray | None = None
        self.r2_: float | None = None

    def fit(self, ds: Dataset) -> TransitionModel:
        states, actions, targets, _ = transition_targets(ds)
        self.coef_ = self._solve(design_matrix(states, actions), targets)
        pred = self.predict(states, actions)[:, TARGET_COLS]
        ss_res = float(((targets - pred) ** 2).sum())
        ss_tot = float(((targets - targets.mean(axis=0)) ** 2).sum())
        self.r2_ = 1.0 - ss_res / ss_tot if ss_tot > 0 else 0.0
        return self

    def _solve(self, A: np.ndarray, Y: np.ndarray) -> np.ndarray:
        reg = self.alpha * np.eye(A.shape[1])
        reg[0, 0] = 0.0  # do not shrink the intercept
        return np.asarray(np.linalg.solve(A.T @ A + reg, A.T @ Y))

    def predict(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Next states (n x 37) for ``states`` (n x 37) and action indices ``actions`` (n,)."""
        if self.coef_ is None:
            raise RuntimeError("TransitionModel is not fitted")
        states = np.asarray(states, dtype=np.float64).reshape(-1, N_STATE)
        actions = np.asarray(actions).reshape(-1)
        raw = self._raw(states, actions.astype(np.int64))
        nxt = states.copy()
        k_e, k_g = len(EMOTION_COLS), len(GAZE_COLS)
        for cols, block in ((EMOTION_COLS, raw[:, :k_e]), (GAZE_COLS, raw[:, k_e : k_e + k_g])):
            block = np.clip(block, 0.0, 1.0)
            total = block.sum(axis=1, keepdims=True)
            uniform = np.full_like(block, 1.0 / block.shape[1])
            nxt[:, cols] = np.where(total > 1e-9, block / np.maximum(total, 1e-9), uniform)
        others = raw[:, k_e + k_g :]
        lows = np.array([0.0] * len(OTHER_USER_COLS))
        highs = np.array(
            [20.0 if STATE_NAMES[c] == "number_of_question_asked" else 1.0 for c in OTHER_USER_COLS]
        )
        nxt[:, OTHER_USER_COLS] = np.clip(others, lows, highs)
        nxt[:, ROBOT_COLS] = apply_robot_actions(states, actions)
        return nxt

    def _raw(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``design_matrix(states, actions) @ coef_`` without building the wide matrix: the
        action-crossed blocks are gathered per row (no multi-threaded BLAS on tiny inputs)."""
        assert self.coef_ is not None
        if getattr(self, "_split_for", None) is not self.coef_:
            c = self.coef_
            n_r, n_s = len(ROBOT_COLS), len(SHARE_COLS)
            i = 1 + N_STATE
            self._w0 = c[:i]
            self._wa = c[i : i + N_ACTIONS]
            cr = c[i + N_ACTIONS : i + N_ACTIONS + N_ACTIONS * n_r].reshape(N_ACTIONS, n_r, -1)
            cs = c[i + N_ACTIONS + N_ACTIONS * n_r :].reshape(N_ACTIONS, n_s, -1)
            self._wx = np.concatenate([cr, cs], axis=1)  # (actions, robot+shares, targets)
            self._cross_cols = np.concatenate([ROBOT_COLS, SHARE_COLS])
            self._split_for = self.coef_
        out = np.einsum("ij,jk->ik", states, self._w0[1:]) + self._w0[0] + self._wa[actions]
        out += np.einsum("ij,ijk->ik", states[:, self._cross_cols], self._wx[actions])
        return np.asarray(out)

    def to_dict(self) -> dict[str, Any]:
        if self.coef_ is None:
            raise RuntimeError("TransitionModel is not fitted")
        return {
            "kind": "ridge",
            "alpha": self.alpha,
            "r2": self.r2_,
            "shape": list(self.coef_.shape),
            "coef": self.coef_.ravel().tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "model file") -> TransitionModel:
        try:
            coef = np.asarray(d["coef"], dtype=np.float64).reshape(d["shape"])
            model = cls(alpha=float(d.get("alpha", 1.0)))
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f"{source}: corrupt transition model ({exc})") from None
        expected = (design_matrix(np.zeros((1, N_STATE)), np.zeros(1)).shape[1], len(TARGET_COLS))
        if coef.shape != expected:
            raise ModelFileError(f"{source}: transition model has shape {coef.shape}, expected {expected}")
        if not np.all(np.isfinite(coef)):
            raise ModelFileError(f"{source}: transition model has coefficients that are not finite")
        model.coef_ = coef
        model.r2_ = d.get("r2")
        return model


# --------------------------------------------------------------------------- the robot's state space
#: The robot's expressive attributes as one-hot groups, in :data:`ROBOT_COLS`-independent order.
ROBOT_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("volume", LEVELS),
    ("speech_rate", LEVELS),
    ("pitch", LEVELS),
    ("gesture", GESTURE_STYLES),
    ("movements", ("off", "on")),
    ("gaze", ("off", "on")),
)


def robot_levels(robot: ExpressiveState) -> tuple[int, ...]:
    """The level index of each of :data:`ROBOT_GROUPS` for an expressive state."""
    return (
        LEVELS.index(robot.volume),
        LEVELS.index(robot.speech_rate),
        LEVELS.index(robot.pitch),
        GESTURE_STYLES.index(robot.gesture_style),
        int(robot.movements),
        int(robot.gaze),
    )


class RobotSpace:
    """Every expressive state of the robot for one gaze strategy (3*3*3*3*2*2 = 324), with the
    deterministic transition table of the 14 adaptive actions.

    The robot part of the MPC's state is exactly this finite set, so a plan over it can be
    searched exhaustively by dynamic programming (:func:`framework.decision.mpc.plan_levels`).
    ``next[s, a]`` is the state after action ``a`` (index into :data:`ADAPTIVE_ACTIONS`) in
    state ``s``; ``changed[s, a]`` whether the action changed the state (``louder`` at high
    volume and ``nothing`` do not); ``onehot[s]`` the 16 one-hot group columns of state ``s``.
    """

    def __init__(self, gaze_strategy: str = "human") -> None:
        self.gaze_strategy = gaze_strategy
        self.states: tuple[ExpressiveState, ...] = tuple(
            ExpressiveState(
                volume=v,
                speech_rate=r,
                pitch=p,
                gesture_style=g,
                movements=m,
                gaze=z,
                gaze_strategy=gaze_strategy,
            )
            for v, r, p, g, m, z in itertools.product(
                LEVELS, LEVELS, LEVELS, GESTURE_STYLES, (False, True), (False, True)
            )
        )
        self._index = {s: i for i, s in enumerate(self.states)}
        self.next = np.array(
            [[self._index[s.apply(a)] for a in ADAPTIVE_ACTIONS] for s in self.states], dtype=np.int64
        )
        self.changed = self.next != np.arange(len(self.states))[:, None]
        self.levels = np.array([robot_levels(s) for s in self.states], dtype=np.int64)
        self.onehot = robot_onehot(self.levels)

    def __len__(self) -> int:
        return len(self.states)

    def index(self, robot: ExpressiveState) -> int:
        """The id of ``robot`` (its gaze strategy is replaced by this space's)."""
        return self._index[robot.with_gaze_strategy(self.gaze_strategy)]


_SPACES: dict[str, RobotSpace] = {}


def robot_space(gaze_strategy: str = "human") -> RobotSpace:
    """The (cached) :class:`RobotSpace` of a gaze strategy."""
    space = _SPACES.get(gaze_strategy)
    if space is None:
        space = _SPACES[gaze_strategy] = RobotSpace(gaze_strategy)
    return space


_GROUP_SIZES = np.array([len(v) for _, v in ROBOT_GROUPS])
_GROUP_OFFSETS = np.concatenate([[0], np.cumsum(_GROUP_SIZES)[:-1]])
N_ROBOT_ONEHOT = int(_GROUP_SIZES.sum())  # 16
N_ROBOT_STATES = int(np.prod(_GROUP_SIZES))  # 324 per gaze strategy
_PAIRS = [(i, j) for i in range(len(ROBOT_GROUPS)) for j in range(i + 1, len(ROBOT_GROUPS))]


def robot_onehot(levels: np.ndarray) -> np.ndarray:
    """(n, 16) one-hot columns of the robot groups from (n, 6) level indices."""
    levels = np.asarray(levels, dtype=np.int64).reshape(-1, len(ROBOT_GROUPS))
    out = np.zeros((levels.shape[0], N_ROBOT_ONEHOT))
    rows = np.arange(levels.shape[0])
    for g in range(len(ROBOT_GROUPS)):
        out[rows, _GROUP_OFFSETS[g] + levels[:, g]] = 1.0
    return out


def robot_levels_from_cols(robot_cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(levels (n, 6), gaze strategy index (n,)) from the :data:`ROBOT_COLS` of state rows."""
    codes = _group_codes(np.asarray(robot_cols, dtype=np.float64).reshape(-1, len(ROBOT_COLS)))
    return codes[:, :6], codes[:, 6]


# --------------------------------------------------------------------------- the level model
#: The user's columns the level model sees (everything but the robot's columns).
USER_COLS = np.array([i for i in range(N_STATE) if i not in set(ROBOT_COLS)])
N_STRATEGIES = len(GAZE_STRATEGIES)


def level_features(
    user: np.ndarray, levels: np.ndarray, strategy: np.ndarray, changed: np.ndarray
) -> np.ndarray:
    """The level model's design matrix (see :class:`LevelModel`).

    ``user``: (n, 22) user columns of the state *before* the action (:data:`USER_COLS`);
    ``levels``: (n, 6) the robot's group levels *after* the action; ``strategy``: (n,) gaze
    strategy index; ``changed``: (n,) whether the action changed the robot's state.
    """
    n = levels.shape[0]
    oh = robot_onehot(levels)
    pairs = [
        (
            oh[:, _GROUP_OFFSETS[i] : _GROUP_OFFSETS[i] + _GROUP_SIZES[i], None]
            * oh[:, None, _GROUP_OFFSETS[j] : _GROUP_OFFSETS[j] + _GROUP_SIZES[j]]
        ).reshape(n, -1)
        for i, j in _PAIRS
    ]
    strat = np.zeros((n, N_STRATEGIES))
    strat[np.arange(n), np.asarray(strategy, dtype=np.int64)] = 1.0
    gaze_on = oh[:, _GROUP_OFFSETS[5] + 1]
    ch = np.asarray(changed, dtype=np.float64).reshape(n, 1)
    return np.hstack(
        [
            np.ones((n, 1)),
            np.asarray(user, dtype=np.float64).reshape(n, -1),
            strat,
            strat * gaze_on[:, None],
            oh,
            *pairs,
            ch,
            (1.0 - ch) * oh,
        ]
    )


def _n_level_features() -> int:
    features = level_features(np.zeros((1, len(USER_COLS))), np.zeros((1, 6)), np.zeros(1), np.zeros(1))
    return int(features.shape[1])


#: Columns of :func:`level_features` that do not depend on the user (the robot part).
_N_USER_FEATURES = 1 + len(USER_COLS)


class LevelModel:
    """The expected *level* of the user's next observation for every robot state.

    Multi-output ridge regression of the 13 emotion and gaze shares observed after an action
    (the sample's "after" columns) on: the user's columns before it, the gaze strategy (and its
    cross with robot gaze on/off), the robot's state **after** the action as one-hot groups, all
    pairwise crosses of those groups (so a liking of vivid gestures *only with* fast speech is
    representable), whether the action changed the state, and that flag crossed with the state
    (doing nothing in an uncomfortable state costs, changing at all may cost). Eq. 1's weights
    times the predicted shares is the predicted level ``w . E[shares]``: Eq. 1 is linear in the
    shares, so the expected level is exact for the expected shares (nothing non-linear is fed a
    point prediction). Prediction for all 324 robot states of a gaze strategy is one small
    matrix product, cached per strategy.

    The user's columns enter additively: they shift every robot state's level alike, so the
    *ranking* of robot states - what the planner acts on - depends on the gaze strategy and on
    what the model learnt about this population (and, after adaptation, this person), not on
    the current round's noise. :meth:`sd_table` gives the standard deviation of each state's
    predicted level from the ridge posterior (residual variance of the level times the state's
    leverage), for risk-averse planning (``mean - lambda * sd``).
    """

    def __init__(self, alpha: float = 1.0) -> None:
        self.alpha = alpha
        self.coef_: np.ndarray | None = None
        self.resid_cov_: np.ndarray | None = None
        self.leverage_: np.ndarray | None = None  # (strategies, 324, 2): robot-part leverage
        self.r2_: float | None = None
        self._tables: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ fitting
    @staticmethod
    def training_rows(ds: Dataset) -> tuple[np.ndarray, np.ndarray]:
        """(design matrix, 13 after-shares) of every sample of ``ds``."""
        X = ds.X
        return LevelModel.rows_from_samples(X[:, :N_STATE], X[:, ACTION_INDEX], X[:, ACTION_INDEX + 1 :])

    @staticmethod
    def rows_from_samples(
        states: np.ndarray, actions: np.ndarray, after: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Design matrix and targets from states (n, 37), actions (n,) and after columns (n, 13)."""
        states = np.asarray(states, dtype=np.float64).reshape(-1, N_STATE)
        actions = np.asarray(actions).reshape(-1).astype(np.int64)
        after_robot = apply_robot_actions(states, actions)
        levels_after, strategy = robot_levels_from_cols(after_robot)
        levels_before, _ = robot_levels_from_cols(states[:, ROBOT_COLS])
        changed = (levels_after != levels_before).any(axis=1)
        A = level_features(states[:, USER_COLS], levels_after, strategy, changed)
        after_cols = np.array([list(AFTER_NAMES).index(f"after_{STATE_NAMES[c]}") for c in SHARE_COLS])
        return A, np.asarray(after, dtype=np.float64).reshape(-1, len(AFTER_NAMES))[:, after_cols]

    def fit(self, ds: Dataset, sample_weight: np.ndarray | None = None) -> LevelModel:
        """Fit on every sample of ``ds`` (optionally weighted, e.g. a person's samples 1, base 0.05)."""
        A, Y = self.training_rows(ds)
        return self.fit_rows(A, Y, sample_weight)

    def fit_rows(self, A: np.ndarray, Y: np.ndarray, sample_weight: np.ndarray | None = None) -> LevelModel:
        if A.shape[0] < 2:
            raise DatasetError("a level model needs at least two samples")
        w = np.ones(A.shape[0]) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
        reg = self.alpha * np.eye(A.shape[1])
        reg[0, 0] = 0.0
        Aw = A * w[:, None]
        gram_inv = np.linalg.inv(A.T @ Aw + reg)
        self.coef_ = gram_inv @ (Aw.T @ Y)
        resid = Y - A @ self.coef_
        wsum = float(w.sum())
        self.resid_cov_ = (resid * w[:, None]).T @ resid / max(wsum, 1e-12)
        mean = (w[:, None] * Y).sum(axis=0) / max(wsum, 1e-12)
        ss_tot = float((w[:, None] * (Y - mean) ** 2).sum())
        self.r2_ = 1.0 - float((w[:, None] * resid**2).sum()) / ss_tot if ss_tot > 0 else 0.0
        # var(w . y_hat(s)) = (w' C w) * x_s' G^-1 x_s for a robot state's features x_s (the user
        # part held at its weighted mean), G the regularised weighted Gram matrix
        ubar = (w[:, None] * A[:, 1:_N_USER_FEATURES]).sum(axis=0) / max(wsum, 1e-12)
        lev = np.zeros((N_STRATEGIES, N_ROBOT_STATES, 2))
        for k, strat in enumerate(GAZE_STRATEGIES):
            space = robot_space(strat)
            for c in (0, 1):
                x = self._state_rows(space, ubar, k, c)
                lev[k, :, c] = np.einsum("ij,jk,ik->i", x, gram_inv, x)
        self.leverage_ = np.maximum(lev, 0.0)
        self._tables = {}
        return self

    @staticmethod
    def _state_rows(space: RobotSpace, user: np.ndarray, strategy: int, changed: int) -> np.ndarray:
        n = len(space)
        return level_features(
            np.repeat(np.asarray(user).reshape(1, -1), n, axis=0),
            space.levels,
            np.full(n, strategy),
            np.full(n, changed),
        )

    # ------------------------------------------------------------------ prediction
    def share_table(self, gaze_strategy: str) -> np.ndarray:
        """(324, 2, 13): the robot part of the predicted shares for every state of the strategy's
        :class:`RobotSpace`, unchanged (``[:, 0]``) or just changed (``[:, 1]``); add
        :meth:`user_shift` for a given user context."""
        if self.coef_ is None:
            raise RuntimeError("LevelModel is not fitted")
        table = self._tables.get(gaze_strategy)
        if table is None:
            space = robot_space(gaze_strategy)
            k = GAZE_STRATEGIES.index(gaze_strategy)
            zero_user = np.zeros(len(USER_COLS))
            rows = [self._state_rows(space, zero_user, k, c) for c in (0, 1)]
            # the intercept stays in the robot part; the user columns are added by user_shift
            table = np.stack([r @ self.coef_ for r in rows], axis=1)
            self._tables[gaze_strategy] = table
        return table

    def user_shift(self, state: np.ndarray) -> np.ndarray:
        """(13,): what the user's columns of a 37-column state add to every state's shares."""
        if self.coef_ is None:
            raise RuntimeError("LevelModel is not fitted")
        u = np.asarray(state, dtype=np.float64).reshape(-1)[USER_COLS]
        return np.asarray(u @ self.coef_[1:_N_USER_FEATURES])

    def level_table(self, state: np.ndarray, weights: np.ndarray, gaze_strategy: str) -> np.ndarray:
        """(324, 2): predicted level ``w . E[shares]`` of the next observation per robot state."""
        return np.asarray((self.share_table(gaze_strategy) + self.user_shift(state)) @ weights)

    def sd_table(self, weights: np.ndarray, gaze_strategy: str) -> np.ndarray:
        """(324, 2): standard deviation of the predicted level per robot state (ridge posterior)."""
        if self.leverage_ is None or self.resid_cov_ is None:
            raise RuntimeError("LevelModel is not fitted")
        var = float(weights @ self.resid_cov_ @ weights)
        out: np.ndarray = np.sqrt(var * self.leverage_[GAZE_STRATEGIES.index(gaze_strategy)])
        return out

    def predict_shares(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(n, 13) expected after-shares of sample rows (for checks; the planner uses tables)."""
        if self.coef_ is None:
            raise RuntimeError("LevelModel is not fitted")
        A, _ = self.rows_from_samples(states, actions, np.zeros((len(np.atleast_1d(actions)), 13)))
        return np.asarray(A @ self.coef_)

    # ------------------------------------------------------------------ storage
    def to_dict(self) -> dict[str, Any]:
        if self.coef_ is None or self.resid_cov_ is None or self.leverage_ is None:
            raise RuntimeError("LevelModel is not fitted")
        return {
            "kind": "level-ridge",
            "alpha": self.alpha,
            "r2": self.r2_,
            "shape": list(self.coef_.shape),
            "coef": self.coef_.ravel().tolist(),
            "resid_cov": self.resid_cov_.ravel().tolist(),
            "leverage": self.leverage_.ravel().tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "model file") -> LevelModel:
        try:
            model = cls(alpha=float(d.get("alpha", 1.0)))
            coef = np.asarray(d["coef"], dtype=np.float64).reshape(d["shape"])
            model.resid_cov_ = np.asarray(d["resid_cov"], dtype=np.float64).reshape(13, 13)
            model.leverage_ = np.asarray(d["leverage"], dtype=np.float64).reshape(
                N_STRATEGIES, N_ROBOT_STATES, 2
            )
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f"{source}: corrupt level model ({exc})") from None
        if coef.shape != (_n_level_features(), len(SHARE_COLS)):
            raise ModelFileError(
                f"{source}: level model has shape {coef.shape}, expected "
                f"{(_n_level_features(), len(SHARE_COLS))}"
            )
        for name, values in (("coefficients", coef), ("residual covariances", model.resid_cov_)):
            if not np.all(np.isfinite(values)):
                raise ModelFileError(f"{source}: level model has {name} that are not finite")
        if not np.all(np.isfinite(model.leverage_)) or np.any(model.leverage_ < 0):
            raise ModelFileError(f"{source}: level model has leverages that are not finite and >= 0")
        cov = model.resid_cov_
        scale = max(1.0, float(np.abs(cov).max()))
        if not np.allclose(cov, cov.T, atol=1e-9 * scale) or np.linalg.eigvalsh(cov).min() < -1e-9 * scale:
            raise ModelFileError(f"{source}: level model's residual covariance is not a covariance matrix")
        model.coef_ = coef
        model.r2_ = d.get("r2")
        return model

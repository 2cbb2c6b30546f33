"""A learned model of how the user's observed state changes after a robot action.

The MPC's horizons above 1 need to know the state a candidate action leads to, so that the
user model can score the next action in it. :class:`TransitionModel` predicts the 37 state
columns of the next decision point from the current state and the action:

* the **robot's** columns (volume, speech rate, pitch, gesture style, movements, gaze, gaze
  strategy) are not learned: they follow :meth:`framework.robot.ExpressiveState.apply`;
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

from functools import lru_cache
from typing import Any

import numpy as np

from framework.dataset import Dataset
from framework.errors import DatasetError, ModelFileError
from framework.events import EMOTIONS, GAZE_DIRECTIONS, GAZE_STRATEGIES
from framework.features import ACTION_INDEX, AFTER_NAMES, N_STATE, STATE_NAMES
from framework.robot import ADAPTIVE_ACTIONS, GESTURE_STYLES, LEVELS, ExpressiveState

N_ACTIONS = len(ADAPTIVE_ACTIONS)
EMOTION_COLS = np.array([STATE_NAMES.index(f"emotion_{e}") for e in EMOTIONS])
GAZE_COLS = np.array([STATE_NAMES.index(f"gaze_looking_on_{g}") for g in GAZE_DIRECTIONS])
#: Robot columns: not learned, they follow ExpressiveState.apply.
ROBOT_COLS = np.array([i for i, n in enumerate(STATE_NAMES)
                       if n.startswith(("robot_state_", "robot_gaze_strategy_"))])
#: The user's other columns, learned from the next round's "before" part.
OTHER_USER_COLS = np.array([i for i in range(N_STATE) if i not in set(EMOTION_COLS) | set(GAZE_COLS)
                            | set(ROBOT_COLS)])
SHARE_COLS = np.concatenate([EMOTION_COLS, GAZE_COLS])
TARGET_COLS = np.concatenate([SHARE_COLS, OTHER_USER_COLS])


def decode_robot(state: np.ndarray) -> ExpressiveState:
    """The robot's expressive state from the robot columns of a 37-column state row."""
    def pick(prefix: str, values: tuple[str, ...]) -> str:
        cols = [STATE_NAMES.index(f"{prefix}{v}") for v in values]
        return values[int(np.argmax(state[cols]))]

    return ExpressiveState(
        volume=pick("robot_state_volume_", LEVELS), speech_rate=pick("robot_state_speech_rate_", LEVELS),
        pitch=pick("robot_state_pitch_", LEVELS), gesture_style=pick("robot_state_gesture_", GESTURE_STYLES),
        movements=bool(state[STATE_NAMES.index("robot_state_movements_on")] > 0.5),
        gaze=bool(state[STATE_NAMES.index("robot_state_gaze_on")] > 0.5),
        gaze_strategy=pick("robot_gaze_strategy_", GAZE_STRATEGIES))


def encode_robot(robot: ExpressiveState) -> np.ndarray:
    """The robot columns (in :data:`ROBOT_COLS` order) of an expressive state."""
    from framework.features import RoundObservation, state_vector

    return state_vector(RoundObservation(), robot)[ROBOT_COLS]


@lru_cache(maxsize=4096)
def _robot_after(robot_cols: bytes, action: int) -> np.ndarray:
    full = np.zeros(N_STATE)
    full[ROBOT_COLS] = np.frombuffer(robot_cols, dtype=np.float64)
    return encode_robot(decode_robot(full).apply(ADAPTIVE_ACTIONS[action]))


def apply_robot_actions(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The robot columns after each row's action (deterministic, from ExpressiveState.apply)."""
    out = np.empty((states.shape[0], len(ROBOT_COLS)))
    rc = np.ascontiguousarray(states[:, ROBOT_COLS])
    for i in range(states.shape[0]):
        out[i] = _robot_after(rc[i].tobytes(), int(actions[i]))
    return out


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
        raise DatasetError("dataset has no consecutive rounds of one simulation; a transition model "
                           "needs them (meta_sim_id, meta_round)")
    after_cols = np.array([list(AFTER_NAMES).index(f"after_{STATE_NAMES[c]}") for c in SHARE_COLS])
    shares = Xs[idx][:, ACTION_INDEX + 1:][:, after_cols]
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
        raw = design_matrix(states, actions) @ self.coef_
        nxt = states.copy()
        k_e, k_g = len(EMOTION_COLS), len(GAZE_COLS)
        for cols, block in ((EMOTION_COLS, raw[:, :k_e]), (GAZE_COLS, raw[:, k_e:k_e + k_g])):
            block = np.clip(block, 0.0, 1.0)
            total = block.sum(axis=1, keepdims=True)
            uniform = np.full_like(block, 1.0 / block.shape[1])
            nxt[:, cols] = np.where(total > 1e-9, block / np.maximum(total, 1e-9), uniform)
        others = raw[:, k_e + k_g:]
        lows = np.array([0.0] * len(OTHER_USER_COLS))
        highs = np.array([20.0 if STATE_NAMES[c] == "number_of_question_asked" else 1.0
                          for c in OTHER_USER_COLS])
        nxt[:, OTHER_USER_COLS] = np.clip(others, lows, highs)
        nxt[:, ROBOT_COLS] = apply_robot_actions(states, actions)
        return nxt

    def to_dict(self) -> dict[str, Any]:
        if self.coef_ is None:
            raise RuntimeError("TransitionModel is not fitted")
        return {"kind": "ridge", "alpha": self.alpha, "r2": self.r2_,
                "shape": list(self.coef_.shape), "coef": self.coef_.ravel().tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "model file") -> TransitionModel:
        try:
            coef = np.asarray(d["coef"], dtype=np.float64).reshape(d["shape"])
            model = cls(alpha=float(d.get("alpha", 1.0)))
        except (KeyError, ValueError, TypeError) as exc:
            raise ModelFileError(f"{source}: corrupt transition model ({exc})") from None
        expected = (design_matrix(np.zeros((1, N_STATE)), np.zeros(1)).shape[1], len(TARGET_COLS))
        if coef.shape != expected:
            raise ModelFileError(f"{source}: transition model has shape {coef.shape}, expected "
                                 f"{expected}")
        model.coef_ = coef
        model.r2_ = d.get("r2")
        return model

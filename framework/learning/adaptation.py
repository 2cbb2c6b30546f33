"""Online adaptation of a user model to one person, between talks (paper section 4.4).

After every talk the decision module hands the talk's samples (state, action, observed
reaction label) to an :class:`Adapter`, which builds the model for the next talk with one of
these strategies (:data:`STRATEGIES`):

``retrain`` (the paper's)
    A fresh model with the base model's hyper-parameters, trained on all of this person's
    samples so far (weight ``new_weight`` = 1) plus ``base_samples`` rows bootstrapped from the
    base dataset (weight ``base_weight`` = 0.05).
``ensemble`` (the paper's variant)
    Keeps the base model and adds one new model per talk (trained on that talk's samples plus
    the bootstrap); the ensemble predicts by soft voting (mean probability).
``continue`` (LightGBM)
    Continues boosting from the current booster (``init_model``) with ``continue_rounds`` more
    rounds on the person's samples plus the bootstrap. Other models fall back to ``retrain``.
``refit`` (LightGBM)
    Keeps the trees and re-estimates the leaf values on the person's samples plus the
    bootstrap (``Booster.refit``, ``refit_decay``). Other models fall back to ``retrain``.

**Exploration** (``exploration`` > 0, the default in adaptation mode). A greedy MPC on a model
trained on the persona never tries an action the persona dislikes, so it can never learn that
*this* person likes it (e.g. calm gestures for a talkative person who dislikes vivid ones).
From the first adapted model on, the model the MPC scores with is an :class:`OptimisticModel`:
for an action that would change the robot's state (``louder`` at ``high`` volume would not),
the predicted probabilities are mixed with a certain ``good`` reaction,
``p' = (1 - b) p + b e_good`` with ``b = exploration / sqrt(1 + n)``, where ``n`` is how often
this person has already experienced that action change the robot's state (counted live,
including the current talk). Rarely tried actions look better than the model thinks; the
optimism fades as the person's reactions to them are learned. This is deterministic (it needs
no random draws), so the same seed still gives the same run. ``exploration=0`` gives the
paper's plain greedy MPC on the adapted model.

:meth:`Adapter.adapt` is plain blocking computation; the decision module runs it through
``clock.run_blocking`` so the event loop (and the robot) keeps running in wall-clock time, and
it runs inline - deterministically - in virtual time. The bootstrap is seeded by
``(seed, talk)``: the same run gives the same models.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.base import clone

from framework.core.errors import AdaptationError, ConfigError, HriError
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.interaction.features import N_STATE, STATE_NAMES
from framework.learning.dataset import Dataset
from framework.learning.user_models.base import ParamSpec, UserModel, encode_labels, register_user_model
from framework.learning.user_models.paper import LightGBMModel

log = logging.getLogger(__name__)

STRATEGIES: tuple[str, ...] = ("retrain", "ensemble", "continue", "refit")
N_INPUT = N_STATE + 1

#: When an action leaves the robot's state unchanged: action -> (state column, value). An action
#: is a no-op exactly when ``row[column] == value`` (``nothing`` always is; see tests).
_NOOP_WHEN: dict[str, tuple[str, float]] = {
    "louder": ("robot_state_volume_high", 1.0),
    "quieter": ("robot_state_volume_low", 1.0),
    "gesture_normal": ("robot_state_gesture_normal", 1.0),
    "gesture_calm": ("robot_state_gesture_calm", 1.0),
    "gesture_vivid": ("robot_state_gesture_vivid", 1.0),
    "faster": ("robot_state_speech_rate_high", 1.0),
    "slower": ("robot_state_speech_rate_low", 1.0),
    "pitch_higher": ("robot_state_pitch_high", 1.0),
    "pitch_lower": ("robot_state_pitch_low", 1.0),
    "movements_on": ("robot_state_movements_on", 1.0),
    "movements_off": ("robot_state_movements_on", 0.0),
    "gaze_on": ("robot_state_gaze_on", 1.0),
    "gaze_off": ("robot_state_gaze_on", 0.0),
}
_NOOP_COL = np.array(
    [STATE_NAMES.index(_NOOP_WHEN[a][0]) if a in _NOOP_WHEN else 0 for a in ADAPTIVE_ACTIONS], dtype=np.int64
)
_NOTHING = ADAPTIVE_ACTIONS.index("nothing")
_NOOP_VAL = np.array([_NOOP_WHEN[a][1] if a in _NOOP_WHEN else np.nan for a in ADAPTIVE_ACTIONS])


def changes_state(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For model-input rows (37 state columns + action index): the action indices, and whether
    each row's action changes the robot's expressive state."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, N_INPUT)
    acts = X[:, N_STATE].astype(np.int64)
    cur = X[np.arange(len(X)), _NOOP_COL[acts]]
    return acts, (np.round(cur) != _NOOP_VAL[acts]) & (acts != _NOTHING)


class OptimisticModel(UserModel):
    """A fitted user model made optimistic about actions this person has rarely experienced.

    ``predict_proba`` mixes the wrapped model's probabilities with a certain ``good`` reaction,
    with weight ``exploration / sqrt(1 + n_a)`` for rows whose action ``a`` changes the robot's
    state (``n_a``: how often this person experienced that; ``counts`` is shared with the
    :class:`Adapter` and grows during the talk). Rows whose action would change nothing keep
    the wrapped model's prediction. Not registered: it only exists inside an adaptation.
    """

    name = "optimistic"

    def __init__(
        self, model: UserModel | None = None, counts: np.ndarray | None = None, exploration: float = 0.5
    ) -> None:
        self.model = model
        self.counts = counts
        self.exploration = exploration

    @classmethod
    def of(cls, model: UserModel, counts: np.ndarray, exploration: float) -> OptimisticModel:
        opt = cls(model=model, counts=counts, exploration=exploration)
        opt.classes_ = model.classes_
        opt.n_features_in_ = model.n_features_in_
        return opt

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        raise TypeError("OptimisticModel wraps a fitted model; fit the wrapped model instead")

    def bonus(self, X: np.ndarray) -> np.ndarray:
        """The optimism weight ``b`` of every row (0 for rows whose action changes nothing)."""
        assert self.counts is not None
        acts, eff = changes_state(X)
        b = self.exploration / np.sqrt(1.0 + self.counts[acts])
        return np.where(eff, np.minimum(1.0, b), 0.0)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        assert self.model is not None
        p = np.asarray(self.model.predict_proba(X), dtype=np.float64)
        b = self.bonus(X)[:, None]
        good = np.zeros_like(p)
        good[:, encode_labels(["good"])[0]] = 1.0
        return (1.0 - b) * p + b * good


@register_user_model
class VotingEnsemble(UserModel):
    """Soft-voting ensemble of fitted user models (the paper's ensemble adaptation variant).

    ``fit`` fits a clone of every member on the same data (like scikit-learn's voting
    classifier); :meth:`of` wraps members that are already fitted.
    """

    name = "ensemble"
    param_specs = {"members": ParamSpec("models", none_ok=True)}

    def __init__(self, members: list[UserModel] | None = None) -> None:
        self.members = members

    @classmethod
    def of(cls, members: list[UserModel]) -> VotingEnsemble:
        ens = cls(members=list(members))
        ens.members_ = list(members)
        ens.classes_ = members[0].classes_
        ens.n_features_in_ = members[0].n_features_in_
        return ens

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        if not self.members:
            raise ValueError("VotingEnsemble needs at least one member model")
        self.members_ = [clone(m).fit(X, y, sample_weight=sample_weight) for m in self.members]

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.mean([m.predict_proba(X) for m in self.members_], axis=0)
        return out


@dataclass(frozen=True)
class AdaptationConfig:
    """How to adapt between talks (see the module docs)."""

    strategy: str = "retrain"
    new_weight: float = 1.0
    base_weight: float = 0.05
    base_samples: int = 500
    continue_rounds: int = 50
    refit_decay: float = 0.9
    exploration: float = 0.5

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ConfigError(
                f"unknown adaptation strategy {self.strategy!r} (known: {', '.join(STRATEGIES)})"
            )
        if self.base_samples < 0 or self.new_weight < 0 or self.base_weight < 0 or self.exploration < 0:
            raise ConfigError("adaptation sizes and weights must be non-negative")

    @classmethod
    def from_options(cls, options: dict[str, Any] | None) -> AdaptationConfig:
        known = set(cls.__dataclass_fields__)
        opts = dict(options or {})
        unknown = sorted(set(opts) - known)
        if unknown:
            raise ConfigError(
                f"unknown adaptation option(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})"
            )
        return cls(**opts)


class Adapter:
    """Collects one person's samples and builds the adapted model after each talk."""

    def __init__(
        self,
        base_model: UserModel,
        base: Dataset | None,
        config: AdaptationConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.base_model = base_model
        self.base = base
        self.config = config or AdaptationConfig()
        self.seed = seed
        #: the learned model (base, then adapted); :meth:`adapt` returns it, optimistic if exploring
        self.current: UserModel = base_model
        #: per action (ADAPTIVE_ACTIONS order): how often this person experienced it change the
        #: robot's state (live: updated by :meth:`add`)
        self.tries = np.zeros(len(ADAPTIVE_ACTIONS), dtype=np.float64)
        self._X: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self._talk_X: list[np.ndarray] = []
        self._talk_y: list[np.ndarray] = []
        self.talks_adapted = 0

    @property
    def n_samples(self) -> int:
        """This person's samples so far (earlier talks and the current one)."""
        return int(sum(len(x) for x in self._X) + sum(len(x) for x in self._talk_X))

    @property
    def n_talk_samples(self) -> int:
        """The current talk's samples (they join the history at :meth:`adapt`)."""
        return int(sum(len(x) for x in self._talk_X))

    def add(self, inputs: np.ndarray, labels: Any) -> None:
        """Add samples of the current talk (``inputs``: rows of the 38 model-input columns)."""
        X = np.asarray(inputs, dtype=np.float64).reshape(-1, N_INPUT)
        self._talk_X.append(X)
        self._talk_y.append(encode_labels(np.asarray(labels).reshape(-1)))
        acts, eff = changes_state(X)
        np.add.at(self.tries, acts[eff], 1.0)

    def _for_decisions(self, model: UserModel) -> UserModel:
        """The model the MPC scores with: ``model``, optimistic while exploring."""
        if self.config.exploration <= 0:
            return model
        return OptimisticModel.of(model, self.tries, self.config.exploration)

    def _bootstrap(self, talk: int) -> tuple[np.ndarray, np.ndarray]:
        n = self.config.base_samples
        if self.base is None or n == 0 or len(self.base) == 0:
            return np.zeros((0, N_INPUT)), np.zeros(0, dtype=np.int64)
        rng = np.random.default_rng([self.seed, talk])
        idx = rng.integers(0, len(self.base), size=n)
        return self.base.model_inputs()[idx], encode_labels(self.base.y[idx])

    def _training_set(
        self, Xn: np.ndarray, yn: np.ndarray, talk: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Xb, yb = self._bootstrap(talk)
        X = np.vstack([Xn, Xb])
        y = np.concatenate([yn, yb])
        w = np.concatenate(
            [np.full(len(yn), self.config.new_weight), np.full(len(yb), self.config.base_weight)]
        )
        return X, y, w

    def adapt(self, talk: int) -> UserModel:
        """Build (blocking) and return the model for the talk after ``talk``; the talk's samples
        join the person's history. A failure of the model's own training (e.g. LightGBM refusing
        a parameter) is an :class:`~framework.core.errors.AdaptationError` of one line."""
        try:
            return self._adapt(talk)
        except (HriError, MemoryError):
            raise
        except Exception as exc:  # noqa: BLE001 - any library's training error, e.g. LightGBMError
            first = (str(exc).strip().splitlines() or [""])[0][:200]
            raise AdaptationError(
                f"adapting {self.base_model.name} after talk {talk} failed: {type(exc).__name__}: {first}"
            ) from exc

    def _adapt(self, talk: int) -> UserModel:
        talk_X = np.vstack(self._talk_X) if self._talk_X else np.zeros((0, N_INPUT))
        talk_y = np.concatenate(self._talk_y) if self._talk_y else np.zeros(0, dtype=np.int64)
        self._X.append(talk_X)
        self._y.append(talk_y)
        self._talk_X, self._talk_y = [], []
        all_X, all_y = np.vstack(self._X), np.concatenate(self._y)
        if len(all_y) == 0:
            return self._for_decisions(self.current)
        strategy = self.config.strategy
        base = self.base_model
        if strategy in ("continue", "refit") and not isinstance(base, LightGBMModel):
            log.warning(
                "adaptation strategy %r needs a LightGBM model; %s retrains instead", strategy, base.name
            )
            strategy = "retrain"
        model: UserModel
        if strategy == "retrain":
            X, y, w = self._training_set(all_X, all_y, talk)
            model = clone(base).fit(X, y, sample_weight=w)
        elif strategy == "ensemble":
            if len(talk_y) == 0:
                return self._for_decisions(self.current)
            X, y, w = self._training_set(talk_X, talk_y, talk)
            member = clone(base).fit(X, y, sample_weight=w)
            previous = self.current.members_ if isinstance(self.current, VotingEnsemble) else [self.current]
            model = VotingEnsemble.of([*previous, member])
        elif strategy == "continue":
            X, y, w = self._training_set(all_X, all_y, talk)
            assert isinstance(self.current, LightGBMModel)
            model = copy.deepcopy(self.current).continue_fit(X, y, w, self.config.continue_rounds)
        else:  # refit
            X, y, w = self._training_set(all_X, all_y, talk)
            assert isinstance(base, LightGBMModel)
            refit = copy.deepcopy(base)
            refit._set_booster(base.booster_.refit(X, y, decay_rate=self.config.refit_decay, weight=w))
            model = refit
        self.current = model
        self.talks_adapted += 1
        return self._for_decisions(model)

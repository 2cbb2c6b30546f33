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

from framework.dataset import Dataset
from framework.errors import ConfigError
from framework.features import N_STATE
from framework.user_models.base import UserModel, encode_labels, register_user_model
from framework.user_models.paper import LightGBMModel

log = logging.getLogger(__name__)

STRATEGIES: tuple[str, ...] = ("retrain", "ensemble", "continue", "refit")
N_INPUT = N_STATE + 1


@register_user_model
class VotingEnsemble(UserModel):
    """Soft-voting ensemble of fitted user models (the paper's ensemble adaptation variant).

    ``fit`` fits a clone of every member on the same data (like scikit-learn's voting
    classifier); :meth:`of` wraps members that are already fitted.
    """

    name = "ensemble"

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
        return np.mean([m.predict_proba(X) for m in self.members_], axis=0)


@dataclass(frozen=True)
class AdaptationConfig:
    """How to adapt between talks (see the module docs)."""

    strategy: str = "retrain"
    new_weight: float = 1.0
    base_weight: float = 0.05
    base_samples: int = 2000
    continue_rounds: int = 50
    refit_decay: float = 0.9

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ConfigError(f"unknown adaptation strategy {self.strategy!r} "
                              f"(known: {', '.join(STRATEGIES)})")
        if self.base_samples < 0 or self.new_weight < 0 or self.base_weight < 0:
            raise ConfigError("adaptation sizes and weights must be non-negative")

    @classmethod
    def from_options(cls, options: dict[str, Any] | None) -> AdaptationConfig:
        known = set(cls.__dataclass_fields__)
        opts = dict(options or {})
        unknown = sorted(set(opts) - known)
        if unknown:
            raise ConfigError(f"unknown adaptation option(s) {', '.join(unknown)} "
                              f"(known: {', '.join(sorted(known))})")
        return cls(**opts)


class Adapter:
    """Collects one person's samples and builds the adapted model after each talk."""

    def __init__(self, base_model: UserModel, base: Dataset | None,
                 config: AdaptationConfig | None = None, seed: int = 0) -> None:
        self.base_model = base_model
        self.base = base
        self.config = config or AdaptationConfig()
        self.seed = seed
        self.current: UserModel = base_model
        self._X: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self._talk_X: list[np.ndarray] = []
        self._talk_y: list[np.ndarray] = []
        self.talks_adapted = 0

    @property
    def n_samples(self) -> int:
        return int(sum(len(x) for x in self._X) + sum(len(x) for x in self._talk_X))

    def add(self, inputs: np.ndarray, labels: Any) -> None:
        """Add samples of the current talk (``inputs``: rows of the 38 model-input columns)."""
        X = np.asarray(inputs, dtype=np.float64).reshape(-1, N_INPUT)
        self._talk_X.append(X)
        self._talk_y.append(encode_labels(np.asarray(labels).reshape(-1)))

    def _bootstrap(self, talk: int) -> tuple[np.ndarray, np.ndarray]:
        n = self.config.base_samples
        if self.base is None or n == 0 or len(self.base) == 0:
            return np.zeros((0, N_INPUT)), np.zeros(0, dtype=np.int64)
        rng = np.random.default_rng([self.seed, talk])
        idx = rng.integers(0, len(self.base), size=n)
        return self.base.model_inputs()[idx], encode_labels(self.base.y[idx])

    def _training_set(self, Xn: np.ndarray, yn: np.ndarray,
                      talk: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Xb, yb = self._bootstrap(talk)
        X = np.vstack([Xn, Xb])
        y = np.concatenate([yn, yb])
        w = np.concatenate([np.full(len(yn), self.config.new_weight),
                            np.full(len(yb), self.config.base_weight)])
        return X, y, w

    def adapt(self, talk: int) -> UserModel:
        """Build (blocking) and return the model for the talk after ``talk``; the talk's samples
        join the person's history."""
        talk_X = np.vstack(self._talk_X) if self._talk_X else np.zeros((0, N_INPUT))
        talk_y = np.concatenate(self._talk_y) if self._talk_y else np.zeros(0, dtype=np.int64)
        self._X.append(talk_X)
        self._y.append(talk_y)
        self._talk_X, self._talk_y = [], []
        all_X, all_y = np.vstack(self._X), np.concatenate(self._y)
        if len(all_y) == 0:
            return self.current
        strategy = self.config.strategy
        base = self.base_model
        if strategy in ("continue", "refit") and not isinstance(base, LightGBMModel):
            log.warning("adaptation strategy %r needs a LightGBM model; %s retrains instead",
                        strategy, base.name)
            strategy = "retrain"
        model: UserModel
        if strategy == "retrain":
            X, y, w = self._training_set(all_X, all_y, talk)
            model = clone(base).fit(X, y, sample_weight=w)
        elif strategy == "ensemble":
            if len(talk_y) == 0:
                return self.current
            X, y, w = self._training_set(talk_X, talk_y, talk)
            member = clone(base).fit(X, y, sample_weight=w)
            previous = (self.current.members_ if isinstance(self.current, VotingEnsemble)
                        else [self.current])
            model = VotingEnsemble.of([*previous, member])
        elif strategy == "continue":
            X, y, w = self._training_set(all_X, all_y, talk)
            assert isinstance(self.current, LightGBMModel)
            model = copy.deepcopy(self.current).continue_fit(X, y, w, self.config.continue_rounds)
        else:  # refit
            X, y, w = self._training_set(all_X, all_y, talk)
            assert isinstance(base, LightGBMModel)
            refit = copy.deepcopy(base)
            refit._set_booster(base.booster_.refit(X, y, decay_rate=self.config.refit_decay,
                                                   weight=w))
            model = refit
        self.current = model
        self.talks_adapted += 1
        return model

"""The paper's user models with its hyper-parameters (SPEC section 8, paper section 4.2).

========  ==========================================================================
name      model (paper's configuration as the defaults)
========  ==========================================================================
dt        Decision Tree, gini
rf        Random Forest, gini, 500 trees, max_features 0.4
adaboost  AdaBoost (SAMME, decision stumps), 1000 estimators, learning rate 0.4
lgbm      LightGBM, subsample 1.0, 500 estimators, learning rate 0.4, num_leaves 80
knn       k nearest neighbours, k = 5
========  ==========================================================================

Every model takes a ``seed`` (where it is stochastic) so that the same seed trains the same
model. Smaller estimator counts (``n_estimators=20``) are for tests and quick runs; the
defaults are the paper's.

LightGBM is trained with :func:`lightgbm.train` directly (not the scikit-learn wrapper) so that
the fitted model is a plain :class:`lightgbm.Booster`: it is stored in LightGBM's own text
format, continues training from an existing booster (``init_model``) and refits its leaves for
online adaptation, and predicts small batches through LightGBM's C API with one thread (the
decision module scores 14 candidates at a time, where thread start-up would dominate).
"""

from __future__ import annotations

import ctypes
from typing import Any, ClassVar

import lightgbm as lgb
import numpy as np
from lightgbm.basic import _LIB, _c_str, _safe_call  # type: ignore[attr-defined]
from sklearn.ensemble import AdaBoostClassifier, RandomForestClassifier
from sklearn.neighbors import KNeighborsClassifier
from sklearn.tree import DecisionTreeClassifier

from framework.interaction.features import LABELS
from framework.learning.user_models.base import (
    N_LABELS,
    UserModel,
    as_inputs,
    check_params,
    encode_labels,
    int_in,
    number_in,
    one_of,
    register_user_model,
    spread_proba,
)
from framework.learning.user_models.lgbm_text import safe_loaded_params, validate_lightgbm_text


class _SklearnModel(UserModel):
    """A user model backed by one scikit-learn classifier (``estimator_``)."""

    def _make_estimator(self) -> Any:
        raise NotImplementedError

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        est = self._make_estimator()
        if sample_weight is not None and self.supports_sample_weight:
            est.fit(X, y, sample_weight=sample_weight)
        else:
            est.fit(X, y)
        self.estimator_ = est

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return spread_proba(self.estimator_.predict_proba(X), self.estimator_.classes_)

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any], n_features: int) -> UserModel:
        model = super()._from_state(params, state, n_features)
        est = getattr(model, "estimator_", None)
        expected = type(model._make_estimator())
        if type(est) is not expected:
            raise ValueError(
                f"{cls.name}: the fitted estimator is a {type(est).__name__}, expected a {expected.__name__}"
            )
        classes = np.asarray(getattr(est, "classes_", None))
        if (
            classes.ndim != 1
            or classes.dtype.kind not in "iu"
            or not 1 <= classes.size <= N_LABELS
            or np.any(np.diff(classes) <= 0)
            or classes.min() < 0
            or classes.max() >= N_LABELS
        ):
            raise ValueError(f"{cls.name}: the estimator's classes must be label indices 0..2")
        return model


@register_user_model
class DecisionTreeModel(_SklearnModel):
    """Decision Tree (gini)."""

    name = "dt"
    param_specs = {"max_depth": int_in(1, 100_000, none_ok=True), "min_samples_leaf": int_in(1, 10**9)}

    def __init__(
        self, criterion: str = "gini", max_depth: int | None = None, min_samples_leaf: int = 1, seed: int = 0
    ) -> None:
        self.criterion = criterion
        self.max_depth = max_depth
        self.min_samples_leaf = min_samples_leaf
        self.seed = seed

    def _make_estimator(self) -> Any:
        return DecisionTreeClassifier(
            criterion=self.criterion,
            max_depth=self.max_depth,
            min_samples_leaf=self.min_samples_leaf,
            random_state=self.seed,
        )


@register_user_model
class RandomForestModel(_SklearnModel):
    """Random Forest (gini, 500 trees, max_features 0.4).

    ``n_jobs`` is used for training; prediction of small batches (the 14 candidates of one
    decision) always runs on one job, because joblib's start-up costs more than the work
    (measured: 31 ms with one job, 118 ms with two).
    """

    name = "rf"
    param_specs = {"max_features": number_in(0.0, 1.0, lo_open=True)}
    SMALL_BATCH: ClassVar[int] = 2000

    def __init__(
        self,
        n_estimators: int = 500,
        max_features: float = 0.4,
        criterion: str = "gini",
        n_jobs: int = 1,
        seed: int = 0,
    ) -> None:
        self.n_estimators = n_estimators
        self.max_features = max_features
        self.criterion = criterion
        self.n_jobs = n_jobs
        self.seed = seed

    def _make_estimator(self) -> Any:
        return RandomForestClassifier(
            n_estimators=self.n_estimators,
            max_features=self.max_features,
            criterion=self.criterion,
            n_jobs=self.n_jobs,
            random_state=self.seed,
        )

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        est = self.estimator_
        est.n_jobs = 1 if X.shape[0] <= self.SMALL_BATCH else self.n_jobs
        return spread_proba(est.predict_proba(X), est.classes_)


@register_user_model
class AdaBoostModel(_SklearnModel):
    """AdaBoost (SAMME over decision stumps; 1000 estimators, learning rate 0.4)."""

    name = "adaboost"

    def __init__(self, n_estimators: int = 1000, learning_rate: float = 0.4, seed: int = 0) -> None:
        self.n_estimators = n_estimators
        self.learning_rate = learning_rate
        self.seed = seed

    def _make_estimator(self) -> Any:
        return AdaBoostClassifier(
            n_estimators=self.n_estimators, learning_rate=self.learning_rate, random_state=self.seed
        )


@register_user_model
class KNNModel(_SklearnModel):
    """k nearest neighbours (k = 5). Ignores ``sample_weight`` except that rows of weight 0 are
    dropped (scikit-learn's KNN has no sample weights)."""

    name = "knn"
    supports_sample_weight = False
    param_specs = {"weights": one_of("uniform", "distance")}

    def __init__(self, n_neighbors: int = 5, weights: str = "uniform") -> None:
        self.n_neighbors = n_neighbors
        self.weights = weights

    def _make_estimator(self) -> Any:
        return KNeighborsClassifier(n_neighbors=self.n_neighbors, weights=self.weights)

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        if sample_weight is not None:
            keep = sample_weight > 0
            X, y = X[keep], y[keep]
        est = self._make_estimator()
        est.n_neighbors = min(self.n_neighbors, X.shape[0])
        est.fit(X, y)
        self.estimator_ = est


class _DirectPredictor:
    """LightGBM's C predict called directly with ``num_threads=1`` (no per-call Python checks)."""

    def __init__(self, booster: lgb.Booster) -> None:
        self._lib = _LIB
        self._safe_call = _safe_call
        self._booster = booster  # keeps the handle alive
        self._param = _c_str("num_threads=1")
        self._n_class = booster.num_model_per_iteration()

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=np.float64)
        out = np.empty(X.shape[0] * self._n_class, dtype=np.float64)
        n = ctypes.c_int64(0)
        self._safe_call(
            self._lib.LGBM_BoosterPredictForMat(
                self._booster._handle,
                X.ctypes.data_as(ctypes.c_void_p),
                ctypes.c_int(1),  # float64
                ctypes.c_int32(X.shape[0]),
                ctypes.c_int32(X.shape[1]),
                ctypes.c_int(1),  # row major
                ctypes.c_int(0),
                ctypes.c_int(0),
                ctypes.c_int(-1),  # normal predict, all iterations
                self._param,
                ctypes.byref(n),
                out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
            )
        )
        return out.reshape(X.shape[0], self._n_class)


@register_user_model
class LightGBMModel(UserModel):
    """LightGBM (subsample 1.0, 500 estimators, learning rate 0.4, num_leaves 80).

    Deterministic for a given ``seed`` and ``n_jobs`` (``deterministic=True``,
    ``force_col_wise=True``). ``n_jobs`` defaults to 1: on a busy 2-core machine OpenMP's
    threads made training ten times slower (``n_jobs=0`` uses every core). Always trained as a
    3-class model, so a class absent from the
    training data still has its column.
    """

    name = "lgbm"
    payload_format = "lightgbm-text"
    param_specs = {
        "subsample": number_in(0.0, 1.0, lo_open=True),
        "min_child_samples": int_in(0, 10**9),
        "seed": int_in(-(2**31), 2**31 - 1),  # LightGBM's C int
    }
    #: Batches up to this many rows predict on one thread through the C API directly.
    SMALL_BATCH: ClassVar[int] = 512

    def __init__(
        self,
        n_estimators: int = 500,
        learning_rate: float = 0.4,
        num_leaves: int = 80,
        subsample: float = 1.0,
        min_child_samples: int = 20,
        n_jobs: int = 1,
        seed: int = 0,
    ) -> None:
        self.n_estimators = n_estimators
        self.learning_rate = learning_rate
        self.num_leaves = num_leaves
        self.subsample = subsample
        self.min_child_samples = min_child_samples
        self.n_jobs = n_jobs
        self.seed = seed

    def lgb_params(self) -> dict[str, Any]:
        """The parameters passed to :func:`lightgbm.train`."""
        return {
            "objective": "multiclass",
            "num_class": N_LABELS,
            "learning_rate": self.learning_rate,
            "num_leaves": self.num_leaves,
            "bagging_fraction": self.subsample,
            "bagging_freq": 1 if self.subsample < 1.0 else 0,
            "min_data_in_leaf": self.min_child_samples,
            "num_threads": self.n_jobs,
            "seed": self.seed,
            "deterministic": True,
            "force_col_wise": True,
            "verbose": -1,
        }

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        data = lgb.Dataset(X, label=y, weight=sample_weight, free_raw_data=True)
        self._set_booster(lgb.train(self.lgb_params(), data, num_boost_round=self.n_estimators))

    def _set_booster(self, booster: lgb.Booster) -> None:
        self.booster_ = booster
        try:
            self._direct: _DirectPredictor | None = _DirectPredictor(booster)
        except (ImportError, AttributeError):  # LightGBM internals changed: use the public API
            self._direct = None

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        if X.shape[0] <= self.SMALL_BATCH:
            direct = getattr(self, "_direct", None)
            if direct is not None:
                out: np.ndarray = direct(X)
                return out
            return np.asarray(self.booster_.predict(X, num_threads=1))
        return np.asarray(self.booster_.predict(X))

    def continue_fit(self, X: Any, y: Any, sample_weight: Any = None, n_rounds: int = 50) -> LightGBMModel:
        """Add ``n_rounds`` boosting rounds fitted on new data (LightGBM ``init_model``)."""
        Xa, yi = as_inputs(X, self.n_features_in_), encode_labels(y)
        data = lgb.Dataset(Xa, label=yi, weight=sample_weight, free_raw_data=True)
        self._set_booster(
            lgb.train(
                self.lgb_params(),
                data,
                num_boost_round=n_rounds,
                init_model=self.booster_,
                keep_training_booster=False,
            )
        )
        return self

    def refit_leaves(self, X: Any, y: Any, decay_rate: float = 0.9) -> LightGBMModel:
        """Keep the trees, re-estimate the leaf values on new data (``Booster.refit``)."""
        Xa, yi = as_inputs(X, self.n_features_in_), encode_labels(y)
        self._set_booster(self.booster_.refit(Xa, yi, decay_rate=decay_rate))
        return self

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_direct", None)
        if "booster_" in state:
            state["booster_"] = state["booster_"].model_to_string()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        booster = state.pop("booster_", None)
        self.__dict__.update(state)
        if booster is not None:  # text this process made from a checked booster (deepcopy, pickle)
            restored = lgb.Booster(model_str=booster)
            restored.params = safe_loaded_params(dict(restored.params or {}))
            self._set_booster(restored)

    def _payload(self) -> bytes:
        return str(self.booster_.model_to_string()).encode("utf-8")

    def _state(self) -> dict[str, Any]:  # inside an ensemble: the booster as its text
        return {"booster": str(self.booster_.model_to_string())}

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any], n_features: int) -> UserModel:
        if set(state) != {"booster"} or not isinstance(state["booster"], str):
            raise ValueError("lgbm: the state must be the booster's text")
        return cls._restore(state["booster"].encode("ascii", "replace"), params, n_features)

    @classmethod
    def _restore(cls, payload: bytes, params: dict[str, Any], n_features: int) -> UserModel:
        """A fitted model from LightGBM text, checked before LightGBM parses it."""
        text = validate_lightgbm_text(payload, n_features=n_features, n_classes=N_LABELS)
        check_params(cls, params)
        model = cls(**params)
        booster = lgb.Booster(model_str=text)
        # what refit builds its booster from: never a file, network or device setting of the file
        booster.params = safe_loaded_params(dict(booster.params or {}))
        if booster.num_feature() != n_features or booster.num_model_per_iteration() != N_LABELS:
            raise ValueError(
                f"booster has {booster.num_feature()} features and "
                f"{booster.num_model_per_iteration()} classes, expected {n_features} "
                f"and {N_LABELS}"
            )
        model.classes_ = np.array(LABELS)
        model.n_features_in_ = n_features
        model._set_booster(booster)
        return model

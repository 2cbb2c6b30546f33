"""The user-model interface: predicts the quality of the user's reaction to a robot action.

A user model is a classifier over the 38 model-input columns
(:data:`framework.interaction.features.MODEL_INPUT_NAMES`: the 37 state columns observed before the action
plus the action index) with the three labels of :data:`framework.interaction.features.LABELS`
(``bad``, ``neutral``, ``good``). It follows scikit-learn's estimator API so that it can be
cloned, grid-searched and compared with any scikit-learn tool:

* hyper-parameters are ``__init__`` keyword arguments stored unchanged; constructors do no
  work (``get_params`` / ``set_params`` / ``sklearn.base.clone`` work);
* ``fit(X, y, sample_weight=None)`` returns ``self``; ``y`` holds label strings (or their
  indices into ``LABELS``);
* ``predict_proba(X)`` always has three columns in ``LABELS`` order, also when a class was
  absent from the training data (its column is then 0); ``classes_`` is ``np.array(LABELS)``.

Models are registered by name in :data:`USER_MODELS` (``@register_user_model``) and found
through the ``adaptive_hri.user_models`` entry-point group, exactly like actions and decision
modules. :func:`make_user_model` builds one by name.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin

from framework.core.registry import USER_MODELS_GROUP, Plugin, Registry
from framework.interaction.features import LABELS, MODEL_INPUT_NAMES

N_INPUTS = len(MODEL_INPUT_NAMES)
N_LABELS = len(LABELS)
_LABEL_INDEX = {label: i for i, label in enumerate(LABELS)}


def encode_labels(y: Sequence[Any] | np.ndarray) -> np.ndarray:
    """Label strings (or indices 0..2) -> int indices into :data:`LABELS`."""
    arr = np.asarray(y)
    if arr.ndim != 1:
        raise ValueError(f"labels must be one-dimensional, got shape {arr.shape}")
    if arr.dtype.kind in "iu":
        if arr.size and (arr.min() < 0 or arr.max() >= N_LABELS):
            raise ValueError(f"label indices must be in 0..{N_LABELS - 1}")
        return arr.astype(np.int64)
    out = np.empty(arr.shape[0], dtype=np.int64)
    for i, v in enumerate(arr):
        try:
            out[i] = _LABEL_INDEX[str(v)]
        except KeyError:
            raise ValueError(f"unknown label {v!r} (expected one of {', '.join(LABELS)})") from None
    return out


def as_inputs(X: Any, n_features: int | None = N_INPUTS) -> np.ndarray:
    """``X`` as a 2-D float64 array with the expected number of columns."""
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ValueError(f"inputs must be two-dimensional, got shape {arr.shape}")
    if n_features is not None and arr.shape[1] != n_features:
        raise ValueError(
            f"inputs have {arr.shape[1]} columns, expected {n_features} "
            f"(the model inputs: 37 state columns + action)"
        )
    return arr


class UserModel(Plugin, ClassifierMixin, BaseEstimator):  # type: ignore[misc]  # sklearn is untyped
    """Base class of every user model (see the module docs for the contract).

    Subclasses implement :meth:`_fit` (on int labels) and :meth:`_predict_proba` (returning
    three columns in ``LABELS`` order). Model files store the fitted state as plain data
    (:mod:`framework.learning.user_models.state`): by default every attribute that is not a
    hyper-parameter, which works for NumPy arrays, numbers, strings, lists, dicts and the
    supported scikit-learn estimators; override :meth:`_state` / :meth:`_from_state` for other
    state (check what you read there), or :attr:`payload_format` with :meth:`_payload` /
    :meth:`_restore` for a format of your own (LightGBM keeps its text format).
    """

    #: Registry name (``"lgbm"``, ...).
    #: Whether ``sample_weight`` changes the fit (the KNN model ignores it).
    supports_sample_weight: ClassVar[bool] = True
    #: How :mod:`framework.learning.user_models.files` stores the fitted model: ``"hri-state"`` (plain
    #: data, :meth:`_state`), ``"joblib"`` (a pickle: loads only with ``--trust-model``) or a
    #: model-specific format (:meth:`_payload` / :meth:`_restore`).
    payload_format: ClassVar[str] = "hri-state"
    #: Whether loading a model file predicts a few probe rows to check the model works
    #: (False for models whose predictions consume state, like the random baseline).
    probe_on_load: ClassVar[bool] = True
    #: Type and range of each hyper-parameter (:class:`ParamSpec`) where :data:`PARAM_BOUNDS`
    #: has none or another: checked for parameters read from a model file (:func:`check_params`).
    param_specs: ClassVar[Mapping[str, ParamSpec]] = {}

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> UserModel:
        Xa = as_inputs(X, None)
        yi = encode_labels(y)
        if Xa.shape[0] != yi.shape[0]:
            raise ValueError(f"X has {Xa.shape[0]} rows but y has {yi.shape[0]}")
        if Xa.shape[0] == 0:
            raise ValueError("cannot fit a user model on zero rows")
        w = None
        if sample_weight is not None:
            w = np.asarray(sample_weight, dtype=np.float64).reshape(-1)
            if w.shape[0] != Xa.shape[0]:
                raise ValueError(f"sample_weight has {w.shape[0]} entries, expected {Xa.shape[0]}")
            if np.any(w < 0) or not np.all(np.isfinite(w)):
                raise ValueError("sample_weight must be finite and non-negative")
        self.classes_ = np.array(LABELS)
        self.n_features_in_ = Xa.shape[1]
        self._fit(Xa, yi, w)
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """Probabilities of ``bad``, ``neutral``, ``good`` (in that order) for every row."""
        if not hasattr(self, "n_features_in_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted; call fit() first")
        return self._predict_proba(as_inputs(X, self.n_features_in_))

    def predict(self, X: Any) -> np.ndarray:
        """The most probable label for every row."""
        out: np.ndarray = self.classes_[np.argmax(self.predict_proba(X), axis=1)]
        return out

    @abstractmethod
    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        """Fit on float inputs and int labels (indices into ``LABELS``)."""

    @abstractmethod
    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        """(n, 3) probabilities in ``LABELS`` order."""

    # -- persistence hooks (see framework.learning.user_models.files) ------------------------------
    def _state(self) -> dict[str, Any]:
        """The fitted state for the ``hri-state`` format: every attribute that is not a
        hyper-parameter (``classes_`` is implied by the labels)."""
        params = set(self.get_params(deep=False))
        return {
            k: v
            for k, v in vars(self).items()
            if k not in params and k != "classes_" and not k.startswith("__")
        }

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any], n_features: int) -> UserModel:
        """Rebuild a fitted model from its parameters and :meth:`_state` (already decoded as
        data). Overrides check what they read; raise ``ValueError`` for a bad state."""
        check_params(cls, params)
        model = cls(**params)
        set_attributes(model, state, cls.name)
        model.classes_ = np.array(LABELS)
        return model

    def _payload(self) -> bytes:
        """The fitted model as bytes in :attr:`payload_format` (non-joblib formats only)."""
        raise NotImplementedError

    @classmethod
    def _restore(cls, payload: bytes, params: dict[str, Any], n_features: int) -> UserModel:
        """Rebuild a fitted model from :meth:`_payload` output (non-joblib formats only)."""
        raise NotImplementedError

    def describe(self) -> str:
        """One line for tables and transcripts: name and non-default hyper-parameters."""
        params = self.get_params(deep=False)
        return f"{self.name}({', '.join(f'{k}={v!r}' for k, v in sorted(params.items()))})"


@dataclass(frozen=True)
class ParamSpec:
    """What one hyper-parameter read from a model file may be: its type and range.

    Every built-in model declares one for each of its parameters (:attr:`UserModel.param_specs`),
    so that a crafted or hand-edited file is refused when it loads, with one line naming the
    parameter, instead of failing inside LightGBM or scikit-learn at the first adaptation.
    """

    kind: str  # "int" | "number" | "choice" | "models"
    lo: float = 0.0
    hi: float = 0.0
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    none_ok: bool = False

    def expected(self) -> str:
        if self.kind == "choice":
            what = f"one of {', '.join(self.choices)}"
        elif self.kind == "models":
            what = "a list of user models"
        else:
            what = "an integer" if self.kind == "int" else "a finite number"
            if self.kind == "int":
                what += f" in {int(self.lo or 0)}..{int(self.hi or 0)}"
            else:
                what += f" in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        return f"{what} or null" if self.none_ok else what

    def accepts(self, v: Any) -> bool:
        if v is None:
            return self.none_ok
        if self.kind == "choice":
            return isinstance(v, str) and v in self.choices
        if self.kind == "models":
            return isinstance(v, list | tuple) and bool(v) and all(isinstance(m, UserModel) for m in v)
        if isinstance(v, bool) or not isinstance(v, int | np.integer | float | np.floating):
            return False
        if self.kind == "int" and not isinstance(v, int | np.integer):
            return False
        x = float(v)
        if not math.isfinite(x):
            return False
        return (self.lo < x if self.lo_open else self.lo <= x) and x <= self.hi


def int_in(lo: int, hi: int, *, none_ok: bool = False) -> ParamSpec:
    return ParamSpec("int", lo, hi, none_ok=none_ok)


def number_in(lo: float, hi: float, *, lo_open: bool = False) -> ParamSpec:
    return ParamSpec("number", lo, hi, lo_open=lo_open)


def one_of(*choices: str) -> ParamSpec:
    return ParamSpec("choice", choices=choices)


#: Specs shared by the built-in models. The work-sizing ones (threads, trees, leaves) are bounds
#: so that a crafted file cannot make adaptation start a million threads.
PARAM_BOUNDS: dict[str, ParamSpec] = {
    "n_jobs": int_in(-1, 256),
    "n_estimators": int_in(1, 100_000),
    "num_leaves": int_in(2, 131_072),
    "n_neighbors": int_in(1, 1_000_000),
    "n_bins": int_in(1, 100_000),
    "learning_rate": number_in(0.0, 10.0, lo_open=True),
    "seed": int_in(0, 2**32 - 1),  # scikit-learn's random_state
    "criterion": one_of("gini", "entropy", "log_loss"),
}


class ParamError(ValueError):
    """A hyper-parameter read from a model file is unknown, of the wrong type or out of range."""


def check_params(cls: type[UserModel], params: dict[str, Any]) -> None:
    """:class:`ParamError` unless ``params`` are declared options of ``cls``, each of the type and in
    the range its :class:`ParamSpec` says (:attr:`UserModel.param_specs`, then
    :data:`PARAM_BOUNDS`; for parameters read from files)."""
    unknown = sorted(set(params) - set(cls.defaults))
    if unknown:
        raise ParamError(f"{cls.name}: unknown parameter(s) {', '.join(unknown)[:200]}")
    for key, v in params.items():
        spec = cls.param_specs.get(key) or PARAM_BOUNDS.get(key)
        if spec is not None and not spec.accepts(v):
            shown = repr(v) if isinstance(v, str) else str(v)
            raise ParamError(f"{cls.name}: parameter {key} = {shown[:40]} is not {spec.expected()}")


def checked_proba(proba: Any, n_rows: int, who: str = "user model") -> np.ndarray:
    """``proba`` if it is an (n_rows, 3) array of finite probabilities (each in [0, 1], rows
    summing to 1 within 1e-6), else ``ValueError``: a broken or crafted model must not steer
    a decision (defence in depth behind the model-file checks)."""
    arr = np.asarray(proba)
    if arr.shape != (n_rows, N_LABELS):
        raise ValueError(
            f"{who} returned probabilities of shape {arr.shape}, expected ({n_rows}, {N_LABELS})"
        )
    if arr.dtype.kind != "f" or not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} returned probabilities that are not finite numbers")
    if arr.size and (
        arr.min() < -1e-9 or arr.max() > 1 + 1e-9 or np.max(np.abs(arr.sum(axis=1) - 1.0)) > 1e-6
    ):
        raise ValueError(
            f"{who} returned values that are not probabilities (outside [0, 1] or rows not summing to 1)"
        )
    return arr


def spread_proba(proba: np.ndarray, classes: np.ndarray) -> np.ndarray:
    """Place an estimator's columns (for int ``classes`` it saw) into the 3 ``LABELS`` columns."""
    out = np.zeros((proba.shape[0], N_LABELS), dtype=np.float64)
    out[:, np.asarray(classes, dtype=np.int64)] = proba
    return out


M = TypeVar("M", bound=type[UserModel])

#: name -> user-model class.
USER_MODELS: Registry[type[UserModel]] = Registry("user model", USER_MODELS_GROUP)


def register_user_model(cls: M) -> M:
    """Class decorator: make a user model available by its ``name``."""
    return USER_MODELS.register_class(cls)


def make_user_model(name: str, **params: Any) -> UserModel:
    """Build the registered user model ``name`` with hyper-parameters ``params``
    (:meth:`~framework.core.registry.Registry.build`: unknown ones are an error naming those it
    takes)."""
    model: UserModel = USER_MODELS.build(name, params)
    return model


def set_attributes(obj: Any, attrs: Any, what: str) -> None:
    """Set data attributes on a freshly built object (in its ``__dict__``: no setters run)."""
    if not isinstance(attrs, dict):
        raise ValueError(f"{what}: attributes must be an object")
    for key, val in attrs.items():
        if not key.isidentifier() or key.startswith("__") or hasattr(type(obj), key):
            raise ValueError(f"{what}: attribute name {key[:40]!r} is not allowed")
        obj.__dict__[key] = val

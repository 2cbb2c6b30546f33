"""Outlier removal before training (SPEC section 8): Isolation Forest, Local Outlier Factor,
One-class SVM, each flagging 1% of the training rows (option ``contamination`` / ``nu``,
default 0.01).

Only the training rows are filtered; the held-out test rows never are (so metrics stay
comparable with and without outlier removal, as in the paper's Tables 2-5).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from sklearn.ensemble import IsolationForest
from sklearn.neighbors import LocalOutlierFactor
from sklearn.preprocessing import StandardScaler
from sklearn.svm import OneClassSVM

from framework.core.errors import ConfigError
from framework.core.registry import OUTLIER_METHODS_GROUP, Plugin, Registry


class OutlierMethod(Plugin):
    """A way of flagging outlier rows before training (a plug-in: ``@register_outlier_method``,
    entry point group ``adaptive_hri.outlier_methods``). Its options are its constructor's
    keyword defaults, bound by :meth:`Registry.build <framework.core.registry.Registry.build>`;
    a run provides ``seed`` to the methods that declare it."""

    description: ClassVar[str] = ""

    def mask(self, X: np.ndarray) -> np.ndarray:
        """Boolean mask of the rows to keep (True = inlier)."""
        raise NotImplementedError


OUTLIER_METHODS: Registry[type[OutlierMethod]] = Registry("outlier method", OUTLIER_METHODS_GROUP)
OM = TypeVar("OM", bound=type[OutlierMethod])

#: The share of the training rows the built-in methods flag (``contamination``; the paper's 1%).
CONTAMINATION = 0.01


def register_outlier_method(cls: OM) -> OM:
    """Class decorator: make an outlier method available by its ``name``."""
    return OUTLIER_METHODS.register_class(cls)


def _share(contamination: float) -> float:
    if isinstance(contamination, bool) or not isinstance(contamination, int | float):
        raise ConfigError(f"option 'contamination' must be a number (got {contamination!r})")
    if not 0.0 < contamination <= 0.5:
        raise ConfigError(f"option 'contamination' must be in (0, 0.5] (got {contamination!r})")
    return float(contamination)


@register_outlier_method
class NoOutlierRemoval(OutlierMethod):
    name = "none"
    description = "no outlier removal"

    def mask(self, X: np.ndarray) -> np.ndarray:
        return np.ones(X.shape[0], dtype=bool)


@register_outlier_method
class IsolationForestMethod(OutlierMethod):
    name = "if"
    description = "Isolation Forest"

    def __init__(self, contamination: float = CONTAMINATION, seed: int = 0) -> None:
        self.contamination = _share(contamination)
        self.seed = seed

    def mask(self, X: np.ndarray) -> np.ndarray:
        det = IsolationForest(contamination=self.contamination, random_state=self.seed, n_jobs=1)
        out: np.ndarray = np.asarray(det.fit_predict(X)) == 1
        return out


@register_outlier_method
class LocalOutlierFactorMethod(OutlierMethod):
    name = "lof"
    description = "Local Outlier Factor"

    def __init__(self, contamination: float = CONTAMINATION) -> None:
        self.contamination = _share(contamination)

    def mask(self, X: np.ndarray) -> np.ndarray:
        det = LocalOutlierFactor(contamination=self.contamination, n_neighbors=min(20, X.shape[0] - 1))
        out: np.ndarray = np.asarray(det.fit_predict(X)) == 1
        return out


@register_outlier_method
class OneClassSVMMethod(OutlierMethod):
    name = "ocsvm"
    description = "One-class SVM"

    def __init__(self, contamination: float = CONTAMINATION) -> None:
        self.contamination = _share(contamination)

    def mask(self, X: np.ndarray) -> np.ndarray:
        Xs = StandardScaler().fit_transform(X)
        det = OneClassSVM(nu=self.contamination, gamma="scale").fit(Xs)
        # nu only bounds the outlier share; flag exactly the lowest-scoring `contamination`
        score = det.decision_function(Xs)
        return np.asarray(score > np.quantile(score, self.contamination))


@dataclass(frozen=True)
class OutlierResult:
    X: np.ndarray
    y: np.ndarray
    sample_weight: np.ndarray | None
    removed: int
    method: str


def outlier_mask(
    X: np.ndarray, method: str, options: Mapping[str, Any] | None = None, *, seed: int = 0
) -> np.ndarray:
    """Boolean mask of the rows to keep (True = inlier): outlier method ``method`` built by the
    registry with ``options`` (a bad name or option is a one-line :class:`ConfigError`)."""
    detector: OutlierMethod = OUTLIER_METHODS.build(method, options, provided={"seed": seed})
    if X.shape[0] < 10:
        return np.ones(X.shape[0], dtype=bool)
    return detector.mask(X)


def remove_outliers(
    X: np.ndarray,
    y: np.ndarray,
    sample_weight: np.ndarray | None = None,
    *,
    method: str = "none",
    options: Mapping[str, Any] | None = None,
    seed: int = 0,
) -> OutlierResult:
    """Drop the rows ``method`` (with ``options``) flags as outliers."""
    keep = outlier_mask(X, method, options, seed=seed)
    w = None if sample_weight is None else sample_weight[keep]
    return OutlierResult(X[keep], y[keep], w, int((~keep).sum()), method)

"""Outlier removal before training (SPEC section 8): Isolation Forest, Local Outlier Factor,
One-class SVM, each flagging 1% of the training rows (``contamination`` / ``nu`` = 0.01).

Only the training rows are filtered; the held-out test rows never are (so metrics stay
comparable with and without outlier removal, as in the paper's Tables 2-5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, TypeVar

import numpy as np
from sklearn.ensemble import IsolationForest
from sklearn.neighbors import LocalOutlierFactor
from sklearn.preprocessing import StandardScaler
from sklearn.svm import OneClassSVM

from framework.core.registry import Plugin, Registry


class OutlierMethod(Plugin):
    """A way of flagging outlier rows before training (a plug-in: ``@register_outlier_method``,
    entry point group ``adaptive_hri.outlier_methods``)."""

    description: ClassVar[str] = ""

    def mask(self, X: np.ndarray, contamination: float, seed: int) -> np.ndarray:
        """Boolean mask of the rows to keep (True = inlier)."""
        raise NotImplementedError


OUTLIER_METHODS: Registry[type[OutlierMethod]] = Registry("outlier method", "adaptive_hri.outlier_methods")
OM = TypeVar("OM", bound=type[OutlierMethod])


def register_outlier_method(cls: OM) -> OM:
    """Class decorator: make an outlier method available by its ``name``."""
    return OUTLIER_METHODS.register_class(cls)


@register_outlier_method
class NoOutlierRemoval(OutlierMethod):
    name = "none"
    description = "no outlier removal"

    def mask(self, X: np.ndarray, contamination: float, seed: int) -> np.ndarray:
        return np.ones(X.shape[0], dtype=bool)


@register_outlier_method
class IsolationForestMethod(OutlierMethod):
    name = "if"
    description = "Isolation Forest"

    def mask(self, X: np.ndarray, contamination: float, seed: int) -> np.ndarray:
        det = IsolationForest(contamination=contamination, random_state=seed, n_jobs=1)
        out: np.ndarray = np.asarray(det.fit_predict(X)) == 1
        return out


@register_outlier_method
class LocalOutlierFactorMethod(OutlierMethod):
    name = "lof"
    description = "Local Outlier Factor"

    def mask(self, X: np.ndarray, contamination: float, seed: int) -> np.ndarray:
        det = LocalOutlierFactor(contamination=contamination, n_neighbors=min(20, X.shape[0] - 1))
        out: np.ndarray = np.asarray(det.fit_predict(X)) == 1
        return out


@register_outlier_method
class OneClassSVMMethod(OutlierMethod):
    name = "ocsvm"
    description = "One-class SVM"

    def mask(self, X: np.ndarray, contamination: float, seed: int) -> np.ndarray:
        Xs = StandardScaler().fit_transform(X)
        det = OneClassSVM(nu=contamination, gamma="scale").fit(Xs)
        # nu only bounds the outlier share; flag exactly the lowest-scoring `contamination`
        score = det.decision_function(Xs)
        return np.asarray(score > np.quantile(score, contamination))


@dataclass(frozen=True)
class OutlierResult:
    X: np.ndarray
    y: np.ndarray
    sample_weight: np.ndarray | None
    removed: int
    method: str


def outlier_mask(X: np.ndarray, method: str, *, contamination: float = 0.01, seed: int = 0) -> np.ndarray:
    """Boolean mask of the rows to keep (True = inlier)."""
    cls = OUTLIER_METHODS.get(method)  # a ConfigError naming the known ones
    if X.shape[0] < 10:
        return np.ones(X.shape[0], dtype=bool)
    return cls().mask(X, contamination, seed)


def remove_outliers(
    X: np.ndarray,
    y: np.ndarray,
    sample_weight: np.ndarray | None = None,
    *,
    method: str = "none",
    contamination: float = 0.01,
    seed: int = 0,
) -> OutlierResult:
    """Drop the rows ``method`` flags as outliers."""
    keep = outlier_mask(X, method, contamination=contamination, seed=seed)
    w = None if sample_weight is None else sample_weight[keep]
    return OutlierResult(X[keep], y[keep], w, int((~keep).sum()), method)

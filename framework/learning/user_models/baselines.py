"""The paper's baselines: Random and One Rule (1R).

* ``random`` predicts a uniformly random label for every row (its probabilities are a random
  point of the simplex, so the decision module's choice among candidates is uniformly random
  too). Seeded: the same seed and the same calls give the same predictions.
* ``one_rule`` is Holte's 1R: for every input column, bin it (columns with few distinct values
  keep their values, continuous ones get quantile bins), predict the (weighted) majority label
  of each bin, and keep the single column whose rule makes the fewest training errors.
  Its probabilities are the (Laplace-smoothed) label shares of the row's bin.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from framework.interaction.features import MODEL_INPUT_NAMES
from framework.learning.user_models.base import N_LABELS, UserModel, int_in, number_in, register_user_model


@register_user_model
class RandomModel(UserModel):
    """Uniformly random labels (seeded)."""

    name = "random"
    probe_on_load = False  # predicting draws from its generator
    param_specs = {"seed": int_in(0, 2**64 - 1)}  # numpy's default_rng

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        self.rng_ = np.random.default_rng(self.seed)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.rng_.dirichlet(np.ones(N_LABELS), size=X.shape[0])


@register_user_model
class OneRuleModel(UserModel):
    """Holte's 1R: the best single column, binned."""

    name = "one_rule"
    param_specs = {"smoothing": number_in(0.0, 1e6)}

    def __init__(self, n_bins: int = 6, smoothing: float = 1.0) -> None:
        self.n_bins = n_bins
        self.smoothing = smoothing

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        w = np.ones(X.shape[0]) if sample_weight is None else sample_weight
        onehot = np.eye(N_LABELS)[y] * w[:, None]
        best: tuple[float, int, np.ndarray, np.ndarray] | None = None
        for j in range(X.shape[1]):
            edges = self._edges(X[:, j])
            bins = np.searchsorted(edges, X[:, j], side="right")
            counts = np.zeros((len(edges) + 1, N_LABELS))
            np.add.at(counts, bins, onehot)
            errors = float(counts.sum() - counts.max(axis=1).sum())
            if best is None or errors < best[0]:
                best = (errors, j, edges, counts)
        assert best is not None
        _, self.feature_, self.edges_, counts = best
        smoothed = counts + self.smoothing
        self.table_ = smoothed / smoothed.sum(axis=1, keepdims=True)

    def _edges(self, col: np.ndarray) -> np.ndarray:
        values = np.unique(col)
        if len(values) <= self.n_bins:
            out: np.ndarray = (values[:-1] + values[1:]) / 2.0
            return out
        qs = np.quantile(col, np.linspace(0, 1, self.n_bins + 1)[1:-1])
        return np.unique(qs)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        bins = np.searchsorted(self.edges_, X[:, self.feature_], side="right")
        return np.asarray(self.table_[bins])

    @classmethod
    def _from_state(cls, params: dict[str, Any], state: dict[str, Any], n_features: int) -> UserModel:
        model = super()._from_state(params, state, n_features)
        feature = getattr(model, "feature_", None)
        edges = np.asarray(getattr(model, "edges_", None))
        table = np.asarray(getattr(model, "table_", None))
        if (
            isinstance(feature, bool)
            or not isinstance(feature, int | np.integer)
            or not 0 <= int(feature) < n_features
        ):
            raise ValueError(f"one_rule: feature_ {feature!r} is not an input column index")
        if (
            edges.ndim != 1
            or edges.dtype.kind != "f"
            or not np.all(np.isfinite(edges))
            or np.any(np.diff(edges) < 0)
        ):
            raise ValueError("one_rule: edges_ must be sorted finite numbers")
        if table.shape != (edges.shape[0] + 1, N_LABELS) or table.dtype.kind != "f":
            raise ValueError(f"one_rule: table_ must have shape ({edges.shape[0] + 1}, {N_LABELS})")
        return model

    @property
    def rule_feature(self) -> str:
        """Name of the column the rule uses."""
        return MODEL_INPUT_NAMES[int(self.feature_)]

"""Training and evaluating user models on a dataset (what ``hri train`` does).

The held-out split is stratified by label and **grouped by simulation**: the 12 rounds of one
simulated talk are correlated (the "before" of a round is the "after" of the previous one), so
they all sit on the same side of the split; otherwise a model would be tested on rounds it has
nearly seen. The split is a seeded :class:`~sklearn.model_selection.StratifiedGroupKFold` with
4 folds, of which one (25%) is held out.

Metrics on the held-out rows: accuracy, macro F1, F1 per class and the confusion matrix (rows:
true label, columns: predicted label, both in :data:`~framework.interaction.features.LABELS` order).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from sklearn.metrics import accuracy_score, confusion_matrix, f1_score
from sklearn.model_selection import StratifiedGroupKFold

from framework.core.errors import DatasetError
from framework.core.reporter import SILENT, Reporter
from framework.interaction.features import LABELS
from framework.learning.dataset import Dataset
from framework.learning.transition_model import LevelModel, TransitionModel
from framework.learning.user_models import USER_MODELS, UserModel, encode_labels, make_user_model
from framework.learning.user_models.outliers import remove_outliers

TEST_SIZE = 0.25


@dataclass(frozen=True)
class Metrics:
    """Classification quality on held-out rows."""

    n: int
    accuracy: float
    macro_f1: float
    f1: dict[str, float]
    confusion: list[list[int]]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class TrainingResult:
    """A trained model with its held-out metrics and what went into it."""

    model: UserModel
    metrics: Metrics | None
    metadata: dict[str, Any] = field(default_factory=dict)
    train_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    test_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: Wall seconds the fit took. Not in :attr:`metadata` (what the model file stores), so that
    #: the same seed writes the same bytes; ``hri train`` prints it.
    train_seconds: float = 0.0


def split_dataset(
    ds: Dataset, *, test_size: float = TEST_SIZE, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (train, test): stratified by label, grouped by simulation, seeded."""
    groups = ds.groups
    n_groups = len(np.unique(groups))
    n_splits = max(2, int(round(1.0 / test_size)))
    if n_groups < n_splits:
        raise DatasetError(
            f"dataset has {n_groups} simulation(s); a grouped {test_size:.0%} test "
            f"split needs at least {n_splits}"
        )
    y = encode_labels(ds.y)
    splitter = StratifiedGroupKFold(n_splits=n_splits, shuffle=True, random_state=seed)
    train, test = next(splitter.split(np.zeros(len(ds)), y, groups))
    return np.sort(train), np.sort(test)


def evaluate(model: UserModel, X: np.ndarray, y: np.ndarray) -> Metrics:
    """Accuracy, macro and per-class F1 and the confusion matrix of ``model`` on ``X, y``."""
    yt = encode_labels(y)
    yp = encode_labels(model.predict(X))
    labels = list(range(len(LABELS)))
    per = f1_score(yt, yp, labels=labels, average=None, zero_division=0)
    return Metrics(
        n=int(len(yt)),
        accuracy=float(accuracy_score(yt, yp)),
        macro_f1=float(f1_score(yt, yp, labels=labels, average="macro", zero_division=0)),
        f1={lab: float(v) for lab, v in zip(LABELS, per, strict=True)},
        confusion=confusion_matrix(yt, yp, labels=labels).astype(int).tolist(),
    )


def with_seed(name: str, params: dict[str, Any], seed: int) -> dict[str, Any]:
    """``params`` plus ``seed`` if the model takes one and it was not given."""
    cls = USER_MODELS.get(name)
    out = dict(params)
    if "seed" in cls.defaults:
        out.setdefault("seed", seed)
    return out


def train_model(
    ds: Dataset,
    model: str,
    params: dict[str, Any] | None = None,
    *,
    outliers: str = "none",
    outlier_options: Mapping[str, Any] | None = None,
    seed: int = 0,
    test_size: float | None = TEST_SIZE,
    source: str = "",
    transition: bool = True,
    reporter: Reporter = SILENT,
) -> TrainingResult:
    """Train ``model`` on the training split of ``ds`` (all of it if ``test_size`` is None).

    Outlier removal (``if``, ``lof``, ``ocsvm``, or a plug-in, with ``outlier_options``) filters
    the training rows only. With
    ``transition`` the metadata also holds a :class:`~framework.learning.transition_model.TransitionModel`
    fitted on the training rows (what the MPC's ``labels`` objective needs for horizons above
    1), when the dataset has consecutive rounds, and a
    :class:`~framework.learning.transition_model.LevelModel` (what its ``levels`` objective needs).
    """
    if len(ds) == 0:
        raise DatasetError(f"{source or 'dataset'}: no rows to train on")
    p = with_seed(model, params or {}, seed)
    estimator = make_user_model(model, **p)
    if test_size is None:
        train_idx, test_idx = np.arange(len(ds)), np.zeros(0, dtype=np.int64)
    else:
        train_idx, test_idx = split_dataset(ds, test_size=test_size, seed=seed)
    X = ds.model_inputs()
    y = encode_labels(ds.y)
    filtered = remove_outliers(
        X[train_idx], y[train_idx], method=outliers, options=outlier_options, seed=seed
    )
    t0 = time.perf_counter()
    with reporter.task(f"training {model} on {len(filtered.y)} rows"):
        estimator.fit(filtered.X, filtered.y)
    seconds = time.perf_counter() - t0
    metrics = evaluate(estimator, X[test_idx], y[test_idx]) if len(test_idx) else None
    meta: dict[str, Any] = {
        "dataset": source,
        "rows": len(ds),
        "train_rows": int(len(filtered.y)),
        "test_rows": int(len(test_idx)),
        "simulations": int(len(np.unique(ds.groups))),
        "seed": seed,
        "outliers": outliers,
        **({"outlier_options": dict(outlier_options)} if outlier_options else {}),
        "outliers_removed": filtered.removed,
        "label_counts": ds.label_counts(),
        "metrics": metrics.to_dict() if metrics else None,
    }
    if transition:
        try:
            meta["transition"] = TransitionModel().fit(ds.subset(train_idx)).to_dict()
        except DatasetError:
            meta["transition"] = None
        try:
            meta["level"] = LevelModel().fit(ds.subset(train_idx)).to_dict()
        except DatasetError:
            meta["level"] = None
    return TrainingResult(estimator, metrics, meta, train_idx, test_idx, round(seconds, 3))

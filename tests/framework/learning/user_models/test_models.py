"""User models: the scikit-learn contract, the paper's models, baselines, outliers, registry."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from framework.core.errors import ConfigError
from framework.interaction.features import LABELS
from framework.learning.training import evaluate, split_dataset, train_model
from framework.learning.user_models import (
    OUTLIER_METHODS,
    USER_MODELS,
    LightGBMModel,
    UserModel,
    make_user_model,
    register_user_model,
    remove_outliers,
)
from tests.support.model_data import small_dataset

SMALL = {"rf": {"n_estimators": 20}, "adaboost": {"n_estimators": 30}, "lgbm": {"n_estimators": 30}}
PAPER = ("dt", "rf", "adaboost", "lgbm", "knn", "random", "one_rule")


@pytest.fixture(scope="module")
def data() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    ds = small_dataset(150)
    train, test = split_dataset(ds, seed=0)
    X, y = ds.model_inputs(), ds.y
    return X[train], y[train], X[test], y[test]


def test_registry_has_the_papers_models() -> None:
    assert set(PAPER) <= set(USER_MODELS)


@pytest.mark.parametrize("name", PAPER)
def test_each_model_fits_and_predicts(name: str, data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, Xte, yte = data
    model = make_user_model(name, **SMALL.get(name, {}))
    assert not hasattr(model, "classes_")  # constructors do no work
    assert clone(model).get_params() == model.get_params()
    assert model.fit(Xtr, ytr) is model
    proba = model.predict_proba(Xte)
    assert proba.shape == (len(Xte), 3)
    assert np.allclose(proba.sum(axis=1), 1.0)
    assert (proba >= 0).all()
    assert list(model.classes_) == list(LABELS)
    pred = model.predict(Xte)
    assert set(pred) <= set(LABELS)
    if name != "random":  # the random baseline draws afresh on every call
        assert np.array_equal(pred, model.classes_[proba.argmax(axis=1)])


@pytest.mark.parametrize("name", ["dt", "rf", "lgbm", "knn", "one_rule", "adaboost"])
def test_missing_class_keeps_its_column(name: str, data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, Xte, _ = data
    keep = ytr != "neutral"
    model = make_user_model(name, **SMALL.get(name, {})).fit(Xtr[keep], ytr[keep])
    proba = model.predict_proba(Xte)
    assert proba.shape == (len(Xte), 3)
    neutral = LABELS.index("neutral")
    assert proba[:, neutral].max() < 0.2  # never seen: (almost) no mass
    assert "neutral" not in set(model.predict(Xte))


def test_lightgbm_beats_the_baselines_by_a_clear_margin() -> None:
    ds = small_dataset(150)
    f1 = {
        name: train_model(ds, name, SMALL.get(name, {}), seed=0).metrics.macro_f1  # type: ignore[union-attr]
        for name in ("lgbm", "random", "one_rule")
    }
    assert f1["lgbm"] > f1["random"] + 0.1, f1
    assert f1["lgbm"] > f1["one_rule"] + 0.1, f1


@pytest.mark.parametrize("name", ["lgbm", "rf", "random", "dt"])
def test_same_seed_same_model(name: str, data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, Xte, _ = data
    a = make_user_model(name, seed=3, **SMALL.get(name, {})).fit(Xtr, ytr).predict_proba(Xte)
    b = make_user_model(name, seed=3, **SMALL.get(name, {})).fit(Xtr, ytr).predict_proba(Xte)
    assert np.array_equal(a, b)


def test_sample_weight_changes_the_fit(data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, Xte, _ = data
    w = np.where(ytr == "good", 50.0, 1.0)
    plain = make_user_model("lgbm", n_estimators=20).fit(Xtr, ytr).predict_proba(Xte)
    weighted = make_user_model("lgbm", n_estimators=20).fit(Xtr, ytr, sample_weight=w).predict_proba(Xte)
    good = LABELS.index("good")
    assert weighted[:, good].mean() > plain[:, good].mean() + 0.05


def test_lightgbm_continue_and_refit(data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, Xte, _ = data
    model = make_user_model("lgbm", n_estimators=10).fit(Xtr, ytr)
    assert isinstance(model, LightGBMModel)
    trees = model.booster_.num_trees()
    model.continue_fit(Xtr[:200], ytr[:200], n_rounds=5)
    assert model.booster_.num_trees() == trees + 5 * 3
    before = model.predict_proba(Xte)
    model.refit_leaves(Xtr[:300], ytr[:300])
    assert model.predict_proba(Xte).shape == before.shape
    assert not np.array_equal(model.predict_proba(Xte), before)


def test_one_rule_uses_one_column(data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, Xte, yte = data
    model = make_user_model("one_rule").fit(Xtr, ytr)
    assert model.rule_feature
    # predictions depend on that column only
    X2 = Xte.copy()
    other = [j for j in range(X2.shape[1]) if j != model.feature_]
    X2[:, other] = 0.0
    assert np.array_equal(model.predict_proba(X2), model.predict_proba(Xte))
    assert evaluate(model, Xte, yte).accuracy > 0.3


@pytest.mark.parametrize("method", [m for m in OUTLIER_METHODS if m != "none"])
def test_outlier_methods_remove_about_one_percent(method: str, data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, _, _ = data
    res = remove_outliers(Xtr, ytr, method=method, seed=0)
    assert 0 < res.removed <= 0.03 * len(ytr)
    assert len(res.X) == len(res.y) == len(ytr) - res.removed


def test_unknown_model_and_parameter_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="unknown user model"):
        make_user_model("nope")
    with pytest.raises(ConfigError, match="does not take option .n_trees. .it takes: criterion"):
        make_user_model("rf", n_trees=3)
    with pytest.raises(ConfigError, match="unknown outlier"):
        remove_outliers(np.zeros((20, 38)), np.zeros(20, dtype=int), method="zscore")


def test_outlier_methods_are_built_with_their_options_by_the_registry(data: tuple[np.ndarray, ...]) -> None:
    Xtr, ytr, _, _ = data
    more = remove_outliers(Xtr, ytr, method="if", options={"contamination": 0.05}, seed=0)
    assert more.removed > remove_outliers(Xtr, ytr, method="if", seed=0).removed
    for options, message in (
        (
            {"contaminaton": 0.05},
            "outlier method 'if' does not take option 'contaminaton'; did you mean "
            "'contamination'? (it takes: contamination, seed)",
        ),
        ({"contamination": "5%"}, "outlier method 'if': option 'contamination' must be a number (got '5%')"),
        ({"contamination": 0.9}, "outlier method 'if': option 'contamination' must be in (0, 0.5] (got 0.9)"),
    ):
        with pytest.raises(ConfigError) as info:
            remove_outliers(Xtr, ytr, method="if", options=options)
        assert str(info.value) == message
    with pytest.raises(ConfigError, match="outlier method 'none' does not take option 'contamination'"):
        remove_outliers(Xtr, ytr, method="none", options={"contamination": 0.05})


def test_register_your_own_model(data: tuple[np.ndarray, ...]) -> None:
    class Prior(UserModel):
        """Always predicts the training label shares."""

        name = "test_prior"

        def __init__(self, smoothing: float = 0.0) -> None:
            self.smoothing = smoothing

        def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
            counts = np.bincount(y, minlength=3) + self.smoothing
            self.prior_ = counts / counts.sum()

        def _predict_proba(self, X: np.ndarray) -> np.ndarray:
            return np.tile(self.prior_, (X.shape[0], 1))

    register_user_model(Prior)
    try:
        Xtr, ytr, Xte, _ = data
        model = make_user_model("test_prior", smoothing=1.0).fit(Xtr, ytr)
        assert model.predict_proba(Xte).shape == (len(Xte), 3)
    finally:
        USER_MODELS.unregister("test_prior")


def test_bad_inputs_are_rejected() -> None:
    model = make_user_model("dt")
    with pytest.raises(ValueError, match="unknown label"):
        model.fit(np.zeros((3, 38)), ["good", "meh", "bad"])
    model.fit(np.zeros((3, 38)), ["good", "bad", "bad"])
    with pytest.raises(ValueError, match="expected 38"):
        model.predict_proba(np.zeros((2, 37)))
    with pytest.raises(RuntimeError, match="not fitted"):
        make_user_model("knn").predict_proba(np.zeros((1, 38)))

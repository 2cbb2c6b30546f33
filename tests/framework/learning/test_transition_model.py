"""The level model's storage: a model file's level data is refused unless it is usable."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from framework.core.errors import ModelFileError
from framework.learning.transition_model import LevelModel
from tests.support.model_data import small_dataset


@pytest.fixture(scope="module")
def stored() -> dict[str, Any]:
    return LevelModel().fit(small_dataset(20)).to_dict()


def _with(d: dict[str, Any], key: str, index: int, value: float) -> dict[str, Any]:
    values = list(d[key])
    values[index] = value
    return {**d, key: values}


def test_round_trip(stored: dict[str, Any]) -> None:
    model = LevelModel.from_dict(stored)
    assert model.coef_ is not None and np.all(
        np.isfinite(model.level_table(np.zeros(37), np.ones(13), "human"))
    )


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize(
    ("key", "what"),
    [
        ("coef", "coefficients that are not finite"),
        ("resid_cov", "residual covariances that are not finite"),
        ("leverage", "leverages that are not finite and >= 0"),
    ],
)
def test_values_must_be_finite(stored: dict[str, Any], key: str, what: str, bad: float) -> None:
    with pytest.raises(ModelFileError, match=f"^m.hrimodel: level model has {what}$"):
        LevelModel.from_dict(_with(stored, key, 0, bad), "m.hrimodel")


def test_leverage_must_not_be_negative(stored: dict[str, Any]) -> None:
    with pytest.raises(ModelFileError, match="leverages that are not finite and >= 0"):
        LevelModel.from_dict(_with(stored, "leverage", 5, -1.0), "m.hrimodel")


def test_residual_covariance_must_be_a_covariance(stored: dict[str, Any]) -> None:
    cov = np.asarray(stored["resid_cov"]).reshape(13, 13)
    with pytest.raises(ModelFileError, match="residual covariance is not a covariance matrix"):
        LevelModel.from_dict({**stored, "resid_cov": (-cov).ravel().tolist()}, "m.hrimodel")
    asym = cov.copy()
    asym[0, 1] += 1.0
    with pytest.raises(ModelFileError, match="residual covariance is not a covariance matrix"):
        LevelModel.from_dict({**stored, "resid_cov": asym.ravel().tolist()}, "m.hrimodel")


@pytest.mark.parametrize(
    "change",
    [
        {"shape": [3, 13]},
        {"resid_cov": [0.0] * 12},
        {"leverage": [0.0]},
        {"coef": "abc"},
        {"coef": None},
    ],
)
def test_wrong_shapes_and_types(stored: dict[str, Any], change: dict[str, Any]) -> None:
    with pytest.raises(ModelFileError, match="^m.hrimodel: (corrupt level model|level model has shape)"):
        LevelModel.from_dict({**stored, **change}, "m.hrimodel")

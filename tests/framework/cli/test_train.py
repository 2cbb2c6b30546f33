"""``hri train`` end to end, and the default-model cache."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from framework.cli.main import main
from framework.learning.dataset import write_dataset
from framework.learning.transition_model import LevelModel
from framework.learning.user_models import load_model
from tests.support.model_data import small_dataset


@pytest.fixture(scope="module")
def data_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("data") / "base.csv"
    write_dataset(small_dataset(150), path)
    return path


def test_train_prints_metrics_and_writes_the_model(
    data_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "lgbm.hrimodel"
    rc = main(
        [
            "train",
            "--data",
            str(data_file),
            "--model",
            "lgbm",
            "--out",
            str(out),
            "--seed",
            "1",
            "--param",
            "n_estimators=20",
            "--no-progress",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0
    for word in ("accuracy", "macro F1", "bad", "neutral", "good", "F1", "split by simulation"):
        assert word in text
    loaded = load_model(out)
    meta = loaded.metadata
    assert meta["seed"] == 1 and meta["rows"] == 1800 and meta["dataset"] == str(data_file.resolve())
    assert meta["train_rows"] + meta["test_rows"] == 1800
    assert abs(meta["test_rows"] / 1800 - 0.25) < 0.05
    assert meta["metrics"]["confusion"] and 0 <= meta["metrics"]["macro_f1"] <= 1
    assert meta["transition"]["coef"]  # the MPC can plan with horizons > 1 from this file
    # ... and with the levels objective, without refitting on the dataset
    assert meta["level"]["kind"] == "level-ridge"
    assert LevelModel.from_dict(meta["level"], str(out)).coef_ is not None
    assert loaded.header["params"]["n_estimators"] == 20


def test_train_json_with_outliers_is_reproducible(
    data_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = []
    for name in ("a", "b"):
        out = tmp_path / f"{name}.hrimodel"
        assert (
            main(
                [
                    "train",
                    "--data",
                    str(data_file),
                    "--model",
                    "dt",
                    "--outliers",
                    "if",
                    "--out",
                    str(out),
                    "--json",
                ]
            )
            == 0
        )
        runs.append(json.loads(capsys.readouterr().out))
        runs[-1].pop("out"), runs[-1].pop("train_seconds")
    assert runs[0] == runs[1]
    assert runs[0]["outliers_removed"] > 0
    # the same seed, the same bytes: header included (before: metadata.train_seconds, wall time)
    assert (tmp_path / "a.hrimodel").read_bytes() == (tmp_path / "b.hrimodel").read_bytes()


def test_split_keeps_simulations_together(data_file: Path) -> None:
    import numpy as np

    from framework.learning.training import split_dataset

    ds = small_dataset(150)
    train, test = split_dataset(ds, seed=3)
    assert not set(ds.groups[train]) & set(ds.groups[test])
    share = {lab: np.mean(ds.y[test] == lab) for lab in ("bad", "neutral", "good")}
    overall = {lab: np.mean(ds.y == lab) for lab in ("bad", "neutral", "good")}
    assert all(abs(share[k] - overall[k]) < 0.05 for k in share)  # stratified


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--model", "nope"], "unknown user model 'nope'"),
        (["--model", "rf", "--param", "n_trees=3"], "does not take option 'n_trees'"),
        (["--model", "rf", "--param", "oops"], "expected NAME=VALUE"),
    ],
)
def test_train_user_errors(
    data_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    rc = main(["train", "--data", str(data_file), "--out", str(tmp_path / "m"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err


def test_train_on_a_bad_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    rc = main(["train", "--data", str(bad), "--model", "dt", "--out", str(tmp_path / "m")])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.csv" in err and "Traceback" not in err


def test_default_model_cache_is_built_once_under_concurrency(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from framework.app.bootstrap import ensure_default_model
    from framework.core.paths import data_dir

    monkeypatch.setenv("HRI_DATA_DIR", str(tmp_path / "data"))
    assert data_dir() == tmp_path / "data"
    results: list[Path] = []
    errors: list[BaseException] = []

    def build() -> None:
        try:
            results.append(ensure_default_model(n_sims=24, params={"n_estimators": 5}, workers=1))
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=build) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(set(results)) == 1
    path = results[0]
    loaded = load_model(path)
    assert loaded.model.name == "lgbm" and loaded.metadata["simulations"] == 24
    assert not [p for p in path.parent.iterdir() if p.suffix == ".tmp"]
    mtime = path.stat().st_mtime_ns
    assert ensure_default_model(n_sims=24, params={"n_estimators": 5}) == path
    assert path.stat().st_mtime_ns == mtime  # cached: not rebuilt

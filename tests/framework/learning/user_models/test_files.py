"""Model files: round trips, metadata, and every way a file can be bad."""

from __future__ import annotations

import hashlib
import io
import json
import time
import warnings
import zlib
from pathlib import Path
from typing import Any

import joblib
import numpy as np
import pytest

from framework.cli.options import TRUST_HELP
from framework.core.errors import ModelFileError
from framework.interaction.features import FEATURE_SCHEMA_VERSION
from framework.learning.user_models import load_model, make_user_model, read_header, save_model
from framework.learning.user_models.files import MAGIC, convert_model, format_version
from tests.support.model_attacks import PICKLE_VARIANTS, popen_pickle, write_model_file
from tests.support.paths import INTERVIEW

rng = np.random.default_rng(0)
X = rng.random((300, 38))
X[:, 37] = rng.integers(0, 14, 300)
Y = np.array(["bad", "neutral", "good"], dtype=object)[(X[:, 5] * 3).astype(int)]
SMALL = {"rf": {"n_estimators": 5}, "adaboost": {"n_estimators": 5}, "lgbm": {"n_estimators": 5}}


def _fitted(name: str) -> Any:
    return make_user_model(name, **SMALL.get(name, {})).fit(X, Y)


@pytest.mark.parametrize("name", ["dt", "rf", "adaboost", "lgbm", "knn", "one_rule", "random"])
def test_round_trip(name: str, tmp_path: Path) -> None:
    model = _fitted(name)
    path = save_model(
        model,
        tmp_path / f"{name}.hrimodel",
        {"dataset": "d.csv", "rows": 300, "seed": 0, "metrics": {"macro_f1": 0.5}},
    )
    loaded = load_model(path)
    assert loaded.metadata["rows"] == 300 and loaded.metadata["metrics"]["macro_f1"] == 0.5
    assert loaded.header["schema_version"] == FEATURE_SCHEMA_VERSION
    assert loaded.header["model"] == name
    assert loaded.model.get_params() == model.get_params()
    assert loaded.header["payload_format"] == ("lightgbm-text" if name == "lgbm" else "hri-state")
    assert path.read_bytes().startswith(b"ADAPTIVE-HRI-MODEL 2\n")
    # bit for bit, also the random baseline (its generator state is stored)
    assert np.array_equal(loaded.model.predict_proba(X), model.predict_proba(X))


def test_lightgbm_is_stored_as_text(tmp_path: Path) -> None:
    path = save_model(_fitted("lgbm"), tmp_path / "m.hrimodel")
    raw = path.read_bytes()
    assert raw.startswith(MAGIC)
    header = read_header(path)
    assert header["payload_format"] == "lightgbm-text"
    payload = raw.split(b"\n", 2)[2]
    assert payload.startswith(b"tree\nversion=")  # LightGBM's own model format


def test_same_model_same_bytes(tmp_path: Path) -> None:
    a = save_model(_fitted("lgbm"), tmp_path / "a.hrimodel", {"seed": 1}).read_bytes()
    b = save_model(_fitted("lgbm"), tmp_path / "b.hrimodel", {"seed": 1}).read_bytes()
    assert a == b


def _split(path: Path) -> tuple[dict[str, Any], bytes]:
    raw = path.read_bytes()[len(MAGIC) :]
    head, payload = raw.split(b"\n", 1)
    return json.loads(head), payload


def _write(path: Path, header: dict[str, Any], payload: bytes, fix_checksum: bool = True) -> Path:
    if fix_checksum:
        header = {
            **header,
            "payload_size": len(payload),
            "payload_sha256": hashlib.sha256(payload).hexdigest(),
        }
    path.write_bytes(MAGIC + json.dumps(header).encode() + b"\n" + payload)
    return path


def test_missing_and_directory(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "nope.hrimodel")
    with pytest.raises(ModelFileError, match="is a directory"):
        load_model(tmp_path)


def test_not_a_model_file(tmp_path: Path) -> None:
    p = tmp_path / "data.csv"
    p.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ModelFileError, match=r"data\.csv: not an adaptive-hri model file"):
        load_model(p)
    empty = tmp_path / "empty.hrimodel"
    empty.write_bytes(b"")
    with pytest.raises(ModelFileError, match="not an adaptive-hri model file"):
        load_model(empty)


@pytest.mark.parametrize("name", ["lgbm", "dt"])
def test_truncated_file(name: str, tmp_path: Path) -> None:
    path = save_model(_fitted(name), tmp_path / "m.hrimodel")
    raw = path.read_bytes()
    for cut in (len(MAGIC) + 10, len(raw) - 100, len(raw) // 2):
        path.write_bytes(raw[:cut])
        with pytest.raises(ModelFileError, match=r"m\.hrimodel: truncated or corrupt"):
            load_model(path)


def test_corrupt_header(tmp_path: Path) -> None:
    path = tmp_path / "m.hrimodel"
    path.write_bytes(MAGIC + b"{not json\n" + b"x")
    with pytest.raises(ModelFileError, match="corrupt model file header"):
        load_model(path)
    path.write_bytes(MAGIC + b'{"model": "lgbm"}\n' + b"x")
    with pytest.raises(ModelFileError, match="missing 'schema_version'"):
        load_model(path)


def test_wrong_schema_version(tmp_path: Path) -> None:
    path = save_model(_fitted("lgbm"), tmp_path / "m.hrimodel")
    header, payload = _split(path)
    _write(path, {**header, "schema_version": "0.9"}, payload)
    with pytest.raises(ModelFileError, match=f"feature schema 0.9.*uses {FEATURE_SCHEMA_VERSION}"):
        load_model(path)


def test_unregistered_model_name(tmp_path: Path) -> None:
    path = save_model(_fitted("dt"), tmp_path / "m.hrimodel")
    header, payload = _split(path)
    _write(path, {**header, "model": "mystery"}, payload)
    with pytest.raises(ModelFileError, match="'mystery' is not a registered user model"):
        load_model(path)


def test_corrupt_lightgbm_payload(tmp_path: Path) -> None:
    path = save_model(_fitted("lgbm"), tmp_path / "m.hrimodel")
    header, _ = _split(path)
    _write(path, header, b"this is not a booster")
    with pytest.raises(ModelFileError, match="invalid model file, refused: not a LightGBM text model"):
        load_model(path)


def _old_pickle_file(model: Any, path: Path) -> Path:
    """A format-1 file as adaptive-hri wrote it before format 2: joblib + zlib."""
    buf = io.BytesIO()
    joblib.dump(model, buf)
    payload = zlib.compress(buf.getvalue(), 6)
    header = {
        "schema_version": FEATURE_SCHEMA_VERSION,
        "model": model.name,
        "params": model.get_params(),
        "n_features": 38,
        "payload_format": "joblib",
        "metadata": {"rows": 300},
    }
    return write_model_file(path, header, payload, version=1)


def test_old_pickle_is_refused_with_how_to_convert(tmp_path: Path) -> None:
    model = _fitted("dt")
    path = _old_pickle_file(model, tmp_path / "old.hrimodel")
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{path}: an old (format 1) pickled model file")
    assert "can run arbitrary code" in msg
    assert f"hri convert-model {path} --out NEW.hrimodel --trust-model" in msg
    trusted = load_model(path, trust=True)
    assert np.array_equal(trusted.model.predict_proba(X), model.predict_proba(X))
    new = convert_model(path, tmp_path / "new.hrimodel", trust=True)
    assert read_header(new)["payload_format"] == "hri-state" and format_version(new) == 2
    converted = load_model(new)
    assert converted.metadata == {"rows": 300}
    assert np.array_equal(converted.model.predict_proba(X), model.predict_proba(X))


def test_old_lightgbm_files_still_load(tmp_path: Path) -> None:
    model = _fitted("lgbm")
    header, payload = _split(save_model(model, tmp_path / "m.hrimodel"))
    old = write_model_file(tmp_path / "old.hrimodel", header, payload, version=1)
    assert format_version(old) == 1
    assert np.array_equal(load_model(old).model.predict_proba(X), model.predict_proba(X))
    with pytest.raises(ModelFileError, match="payload format 'hri-state' is not one of format 1's"):
        load_model(
            write_model_file(
                tmp_path / "odd.hrimodel", {**header, "payload_format": "hri-state"}, payload, version=1
            )
        )


def test_unknown_format_version(tmp_path: Path) -> None:
    path = save_model(_fitted("dt"), tmp_path / "m.hrimodel")
    path.write_bytes(b"ADAPTIVE-HRI-MODEL 9" + path.read_bytes()[len(MAGIC) - 1 :])
    with pytest.raises(ModelFileError, match="model file format '9' is not supported"):
        load_model(path)


@pytest.mark.parametrize("variant", list(PICKLE_VARIANTS))
@pytest.mark.parametrize(
    "version, fmt", [(1, "joblib"), (2, "joblib"), (2, "hri-state"), (2, "lightgbm-text")]
)
def test_probe_pickles_never_run_without_trust(variant: str, version: int, fmt: str, tmp_path: Path) -> None:
    """The probe's four routes to subprocess.Popen (issue 11), each in a file whose header
    and checksum are valid: loading without trust fails with one line and runs nothing."""
    canary = tmp_path / "canary"
    module, attr = PICKLE_VARIANTS[variant]
    payload = zlib.compress(popen_pickle(module, attr, ["/bin/sh", "-c", f"touch {canary}"]))
    name = "lgbm" if fmt == "lightgbm-text" else "dt"
    header = {
        "schema_version": FEATURE_SCHEMA_VERSION,
        "model": name,
        "params": {},
        "n_features": 38,
        "payload_format": fmt,
    }
    path = write_model_file(tmp_path / "evil.hrimodel", header, payload, version=version)
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(f"{path}: ")
    if fmt == "joblib":
        assert "loading a pickle can run arbitrary code, so it is refused" in str(info.value)
    time.sleep(0.2)  # a Popen would have run by now
    assert not canary.exists()


@pytest.mark.parametrize("variant", list(PICKLE_VARIANTS))
def test_probe_pickles_are_live(variant: str, tmp_path: Path) -> None:
    """Control: the same payloads do run code once the caller trusts the file (so the test
    above shows the refusal, not a dud payload)."""
    import importlib

    module, attr = PICKLE_VARIANTS[variant]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            importlib.import_module(module)
    except Exception:  # noqa: BLE001 - e.g. numpy.distutils is gone on Python 3.12
        pytest.skip(f"{module} is not importable here")
    canary = tmp_path / "canary"
    payload = zlib.compress(popen_pickle(module, attr, ["/bin/sh", "-c", f"touch {canary}"]))
    header = {
        "schema_version": FEATURE_SCHEMA_VERSION,
        "model": "dt",
        "params": {},
        "n_features": 38,
        "payload_format": "joblib",
    }
    path = write_model_file(tmp_path / "evil.hrimodel", header, payload, version=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ModelFileError, match="the payload is a Popen"):
            load_model(path, trust=True)
    deadline = time.monotonic() + 10
    while not canary.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert canary.exists()


def test_cli_refuses_old_pickles_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from framework.cli.main import main

    path = _old_pickle_file(_fitted("dt"), tmp_path / "old.hrimodel")
    script = str(INTERVIEW)
    assert main(["run", script, "--model", str(path), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {path}: an old (format 1) pickled model file")
    assert main(["convert-model", str(path), "--out", str(tmp_path / "new.hrimodel")]) == 2
    assert "--trust-model" in capsys.readouterr().err
    assert main(["convert-model", str(path), "--out", str(tmp_path / "new.hrimodel"), "--trust-model"]) == 0
    assert f"wrote {tmp_path / 'new.hrimodel'} (hri-state)" in capsys.readouterr().err
    assert load_model(tmp_path / "new.hrimodel").model.name == "dt"


def test_trust_flag_says_what_it_means(capsys: pytest.CaptureFixture[str]) -> None:
    from framework.cli.main import build_parser

    assert "this file can run arbitrary code: only for files you made" in TRUST_HELP
    for argv in (["run", "--help"], ["serve", "decision", "--help"], ["convert-model", "--help"]):
        with pytest.raises(SystemExit):
            build_parser().parse_args(argv)
        shown = " ".join(capsys.readouterr().out.split())
        assert "--trust-model" in shown and " ".join(TRUST_HELP.split()) in shown, argv


def test_payload_that_is_not_a_model(tmp_path: Path) -> None:
    buf = io.BytesIO()
    joblib.dump({"weights": np.zeros(3)}, buf)
    path = save_model(_fitted("dt"), tmp_path / "m.hrimodel")
    header, _ = _split(path)
    _write(path, {**header, "payload_format": "joblib"}, zlib.compress(buf.getvalue()))
    with pytest.raises(ModelFileError, match="payload is a dict, expected a fitted user model"):
        load_model(path, trust=True)


def test_unfitted_model_cannot_be_saved(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="unfitted"):
        save_model(make_user_model("dt"), tmp_path / "m.hrimodel")


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.full((14, 3), np.nan), "not finite"),
        (np.ones((14, 2)) / 2, "shape"),
        (np.full((14, 3), 2.0), "not probabilities"),
    ],
)
def test_decisions_refuse_what_is_not_probabilities(bad: np.ndarray, match: str) -> None:
    """Defence in depth behind the file checks: the MPC scores only (n, 3) finite probabilities."""
    from framework.decision.mpc import plan
    from framework.interaction.expressive_state import ADAPTIVE_ACTIONS

    class Broken:
        name = "broken"

        def predict_proba(self, X: Any) -> np.ndarray:
            return bad

    with pytest.raises(ValueError, match=match):
        plan(Broken(), np.zeros(37), list(ADAPTIVE_ACTIONS))


def test_metadata_cannot_make_the_mpc_read_another_file(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from framework.decision.mpc import MPCDecision

    secret = tmp_path / "secret.txt"
    secret.write_text("root:SECRET-LINE\n")
    path = save_model(_fitted("dt"), tmp_path / "m.hrimodel", {"dataset": str(secret)})
    mpc = MPCDecision(model=path, adapt=True)
    with caplog.at_level("WARNING"):
        mpc.prepare()
    assert mpc._base is None
    assert "is not a dataset file" in caplog.text and "SECRET" not in caplog.text


def test_transition_model_in_metadata_must_be_finite(tmp_path: Path) -> None:
    from framework.learning.transition_model import TransitionModel
    from tests.support.model_data import small_dataset

    tm = TransitionModel().fit(small_dataset(20)).to_dict()
    assert TransitionModel.from_dict(tm).coef_ is not None
    bad = {**tm, "coef": [float("nan")] + list(tm["coef"])[1:]}
    with pytest.raises(ModelFileError, match="m.hrimodel: transition model has coefficients that are not"):
        TransitionModel.from_dict(bad, "m.hrimodel")


def test_decision_service_loads_a_pickle_only_when_trusted(tmp_path: Path) -> None:
    import asyncio

    from framework.core.bus import EventBus
    from framework.core.clock import VirtualClock
    from framework.decision.service import DecisionService

    path = _old_pickle_file(_fitted("dt"), tmp_path / "old.hrimodel")

    async def start(trust: bool) -> Any:
        svc = DecisionService(EventBus(VirtualClock()), model=path, trust=trust)
        await svc.start()
        await svc.stop()
        return svc._model

    with pytest.raises(ModelFileError, match="pickled model file"):
        asyncio.run(start(False))
    assert asyncio.run(start(True)).name == "dt"


def test_level_model_in_metadata_must_be_finite(tmp_path: Path) -> None:
    """A model file whose level data is not finite is refused when the MPC loads it, not planned with
    (it used to plan ``nothing`` with value NaN every round)."""
    from framework.decision.mpc import MPCDecision
    from framework.learning.transition_model import LevelModel
    from tests.support.model_data import small_dataset

    level = LevelModel().fit(small_dataset(20)).to_dict()
    level["coef"] = [float("nan")] * len(level["coef"])
    path = save_model(_fitted("dt"), tmp_path / "nanlevel.hrimodel", {"level": level})
    mpc = MPCDecision(model=path, horizon=2)
    with pytest.raises(ModelFileError, match="nanlevel.hrimodel: level model has coefficients that are not"):
        mpc.prepare()


def _with_params(path: Path, edit: dict[str, Any]) -> Path:
    """The model file at ``path`` with ``edit`` merged into the parameters it is built from
    (the header's for LightGBM, the plain-data payload's otherwise)."""
    header, payload = _split(path)
    if header["payload_format"] == "lightgbm-text":
        return _write(path, {**header, "params": {**header["params"], **edit}}, payload)
    raw = zlib.decompress(payload)
    nl = raw.index(b"\n")
    doc = json.loads(raw[:nl])
    doc["model"]["params"].update(edit)
    return _write(path, header, zlib.compress(json.dumps(doc).encode() + raw[nl:]))


@pytest.mark.parametrize(
    "name,key,value,expected",
    [
        ("lgbm", "subsample", 5.0, "a finite number in (0, 1]"),
        ("lgbm", "subsample", 0.0, "a finite number in (0, 1]"),
        ("lgbm", "min_child_samples", -5, "an integer in 0..1000000000"),
        ("lgbm", "learning_rate", "x", "a finite number in (0, 10]"),
        ("lgbm", "learning_rate", 1e308, "a finite number in (0, 10]"),
        ("lgbm", "learning_rate", float("nan"), "a finite number in (0, 10]"),
        ("lgbm", "num_leaves", 8.5, "an integer in 2..131072"),
        ("lgbm", "seed", True, "an integer"),
        ("rf", "max_features", 3.0, "a finite number in (0, 1]"),
        ("rf", "criterion", "chaos", "one of gini, entropy, log_loss"),
        ("dt", "max_depth", 0, "an integer in 1..100000 or null"),
        ("dt", "min_samples_leaf", "1", "an integer in 1..1000000000"),
        ("adaboost", "learning_rate", -1.0, "a finite number in (0, 10]"),
        ("knn", "weights", "heavy", "one of uniform, distance"),
        ("one_rule", "smoothing", -1.0, "a finite number in [0, 1e+06]"),
        ("random", "seed", -3, "an integer in 0.."),
    ],
)
def test_every_parameter_is_checked_at_load(
    name: str, key: str, value: Any, expected: str, tmp_path: Path
) -> None:
    """A hand-edited parameter is refused when the file loads (before: LightGBM's 'Check
    failed: (bagging_fraction) <= (1.0)' at the first adaptation, as an internal error)."""
    path = _with_params(save_model(_fitted(name), tmp_path / "m.hrimodel"), {key: value})
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: invalid model file, refused: {name}: parameter {key} = "), msg
    assert msg.endswith(f"is not {expected}") or f"is not {expected}" in msg, msg
    assert "\n" not in msg


def test_every_built_in_parameter_has_a_spec() -> None:
    from framework.learning.user_models.base import PARAM_BOUNDS, USER_MODELS, check_params

    for name in USER_MODELS.names():
        cls = USER_MODELS.get(name)
        if not cls.__module__.startswith("framework."):
            continue
        missing = [k for k in cls.defaults if k not in cls.param_specs and k not in PARAM_BOUNDS]
        assert not missing, f"{name}: no ParamSpec for {missing}"
        check_params(cls, dict(cls.defaults))  # the defaults themselves pass
    ens = USER_MODELS.get("ensemble")
    check_params(ens, {"members": [_fitted("dt")]})
    with pytest.raises(ValueError, match="members = .* is not a list of user models"):
        check_params(ens, {"members": ["dt"]})

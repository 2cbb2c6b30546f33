"""The data-only ``hri-state`` model format: exact round trips of real trained models, and
crafted states refused before scikit-learn sees them (framework/learning/user_models/state.py)."""

from __future__ import annotations

import json
import logging
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from framework.core.errors import ModelFileError
from framework.learning.training import train_model
from framework.learning.user_models import load_model, make_user_model, read_header, save_model
from framework.learning.user_models.base import USER_MODELS, UserModel, register_user_model
from framework.learning.user_models.state import StateError, check_tree
from tests.support.model_attacks import read_model_file, run_isolated, write_model_file
from tests.support.model_data import small_dataset

PAPER_SMALL = {"rf": {"n_estimators": 20}, "adaboost": {"n_estimators": 30}, "lgbm": {"n_estimators": 10}}


@pytest.fixture(scope="module")
def data() -> Any:
    return small_dataset(60)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


@pytest.mark.parametrize(
    "name, outliers",
    [
        ("dt", "none"),
        ("rf", "none"),
        ("rf", "lof"),
        ("adaboost", "none"),
        ("knn", "none"),
        ("knn", "if"),
        ("one_rule", "none"),
        ("random", "none"),
    ],
)
def test_real_models_predict_bit_for_bit_the_same(
    name: str, outliers: str, data: Any, tmp_path: Path
) -> None:
    res = train_model(data, name, PAPER_SMALL.get(name, {}), outliers=outliers, seed=3)
    X = data.model_inputs()
    path = save_model(res.model, tmp_path / "m.hrimodel", res.metadata)
    again = save_model(res.model, tmp_path / "again.hrimodel", res.metadata)
    assert again.read_bytes() == path.read_bytes()  # the same model gives the same bytes
    assert read_header(path)["payload_format"] == "hri-state"
    loaded = load_model(path).model
    assert _bits(loaded.predict_proba(X)) == _bits(res.model.predict_proba(X))
    assert loaded.get_params() == res.model.get_params()
    for a, b in zip(_trees(res.model), _trees(loaded), strict=True):  # the node arrays are identical
        sa, sb = a.__getstate__(), b.__getstate__()
        assert sa["nodes"].tobytes() == sb["nodes"].tobytes()
        assert sa["values"].tobytes() == sb["values"].tobytes() and sa["max_depth"] == sb["max_depth"]


def _trees(model: Any) -> list[Any]:
    est = getattr(model, "estimator_", None)
    if est is not None and hasattr(est, "tree_"):
        return [est.tree_]
    return [e.tree_ for e in getattr(est, "estimators_", [])]


def test_ensemble_of_models_round_trips(data: Any, tmp_path: Path) -> None:
    from framework.learning.adaptation import VotingEnsemble

    X, y = data.model_inputs(), data.y
    members = [make_user_model(n, **PAPER_SMALL.get(n, {})).fit(X, y) for n in ("dt", "knn", "lgbm")]
    ens = VotingEnsemble.of(members)
    loaded = load_model(save_model(ens, tmp_path / "ens.hrimodel")).model
    assert _bits(loaded.predict_proba(X)) == _bits(ens.predict_proba(X))


def test_file_size_is_like_the_pickle(data: Any, tmp_path: Path) -> None:
    import io

    import joblib

    model = make_user_model("rf", n_estimators=20).fit(data.model_inputs(), data.y)
    buf = io.BytesIO()
    joblib.dump(model, buf)
    pickled = len(zlib.compress(buf.getvalue(), 6))
    size = len(read_model_file(save_model(model, tmp_path / "rf.hrimodel"))[1])
    assert 0.5 * pickled < size < 1.5 * pickled


# -- crafted states ---------------------------------------------------------------------------
def _open(payload: bytes) -> tuple[dict[str, Any], list[np.ndarray]]:
    raw = zlib.decompress(payload)
    nl = raw.index(b"\n")
    doc = json.loads(raw[:nl])
    arrays, offset = [], nl + 1
    for spec in doc["arrays"]:
        dt = np.dtype(spec["dtype"])
        n = math.prod(spec["shape"])
        arrays.append(np.frombuffer(raw, dt, n, offset).reshape(spec["shape"]).copy())
        offset += n * dt.itemsize
    return doc, arrays


def _close(doc: dict[str, Any], arrays: list[np.ndarray], *, fix_specs: bool = True) -> bytes:
    if fix_specs:
        doc["arrays"] = [{"dtype": a.dtype.str, "shape": list(a.shape)} for a in arrays]
    head = json.dumps(doc).encode()
    return zlib.compress(head + b"\n" + b"".join(a.tobytes() for a in arrays))


def _tree_refs(doc: dict[str, Any]) -> dict[str, int]:
    tree = doc["model"]["state"]["estimator_"]["$estimator"]["attrs"]["tree_"]["$tree"]
    return {**{k: v["$array"] for k, v in tree["nodes"].items()}, "value": tree["value"]["$array"]}


@pytest.fixture(scope="module")
def dt_file(tmp_path_factory: pytest.TempPathFactory, data: Any) -> Path:
    model = make_user_model("dt", max_depth=4).fit(data.model_inputs(), data.y)
    return save_model(model, tmp_path_factory.mktemp("dt") / "dt.hrimodel")


def _crafted(dt_file: Path, tmp_path: Path, edit: Any, fix_specs: bool = True) -> Path:
    header, payload = read_model_file(dt_file)
    doc, arrays = _open(payload)
    edit(doc, arrays)
    return write_model_file(tmp_path / "crafted.hrimodel", header, _close(doc, arrays, fix_specs=fix_specs))


def _arr(doc: dict[str, Any], arrays: list[np.ndarray], field: str) -> np.ndarray:
    return arrays[_tree_refs(doc)[field]]


def _set_child(field: str, value: int) -> Any:
    def edit(doc: dict[str, Any], arrays: list[np.ndarray]) -> None:
        arr = _arr(doc, arrays, field)
        arr[int(np.flatnonzero(arr >= 0)[0])] = value

    return edit


def _tree_attr(key: str, value: Any) -> Any:
    def edit(doc: dict[str, Any], arrays: list[np.ndarray]) -> None:
        doc["model"]["state"]["estimator_"]["$estimator"]["attrs"]["tree_"]["$tree"][key] = value

    return edit


#: crafted trees: the first ones segfault scikit-learn if they reach it (tried), so every case
#: runs in a subprocess with a timeout
TREE_CASES: dict[str, tuple[Any, str]] = {
    "child_out_of_range": (_set_child("left_child", 10**6), "out of range"),
    "child_is_root": (_set_child("right_child", 0), "out of range"),
    "negative_child": (_set_child("left_child", -7), "out of range"),
    "shared_child": (
        lambda d, a: _arr(d, a, "right_child").__setitem__(0, int(_arr(d, a, "left_child")[0])),
        "reached 2 times",
    ),
    "feature_out_of_range": (lambda d, a: _arr(d, a, "feature").__setitem__(0, 500), "feature"),
    "nan_threshold": (lambda d, a: _arr(d, a, "threshold").__setitem__(0, np.nan), "not finite"),
    "negative_value": (lambda d, a: _arr(d, a, "value").__setitem__((0, 0, 0), -1.0), "negative"),
    "wrong_depth": (_tree_attr("max_depth", 1), "max_depth"),
    "wrong_inputs": (_tree_attr("n_features", 3), "3 inputs"),
    "seven_classes": (_tree_attr("n_classes", [7]), "1..3 classes"),
    "node_count": (_tree_attr("node_count", 3), "must be"),
}

_LOAD = r"""
import json, sys
import numpy as np
from framework.core.errors import ModelFileError
from framework.learning.user_models import load_model
try:
    m = load_model(sys.argv[1]).model
    m.predict_proba(np.random.default_rng(0).random((50, 38)))
    print(json.dumps({"error": None}))
except ModelFileError as exc:
    print(json.dumps({"error": str(exc)}))
"""


@pytest.mark.timeout(300)
@pytest.mark.parametrize("case", list(TREE_CASES))
def test_crafted_tree_is_refused_in_a_subprocess(case: str, dt_file: Path, tmp_path: Path) -> None:
    edit, match = TREE_CASES[case]
    path = _crafted(dt_file, tmp_path, edit)
    out = run_isolated(_LOAD, str(path), timeout=120)
    assert out["error"] is not None, "the crafted tree loaded"
    assert out["error"].startswith(f"{path}: invalid model file, refused: ") and "\n" not in out["error"]
    assert match in out["error"]


def _doc_edit(fn: Any) -> Any:
    return lambda doc, arrays: fn(doc, arrays)


def _estimator(doc: dict[str, Any]) -> dict[str, Any]:
    return doc["model"]["state"]["estimator_"]["$estimator"]


def _state(key: str, value: Any) -> Any:
    return lambda d, a: d["model"]["state"].__setitem__(key, value)


def _attr(key: str, value: Any) -> Any:
    return lambda d, a: _estimator(d)["attrs"].__setitem__(key, value)


OTHER_CASES: dict[str, tuple[Any, str, bool]] = {
    "estimator_class": (lambda d, a: _estimator(d).__setitem__("class", "Pipeline"), "not allowed", True),
    "dotted_class": (
        lambda d, a: _estimator(d).__setitem__("class", "subprocess.Popen"),
        "not allowed",
        True,
    ),
    "dunder_attribute": (_attr("__class__", "x"), "not allowed", True),
    "method_attribute": (_attr("predict_proba", 1), "not allowed", True),
    "unknown_tag": (_state("x", {"$pickle": "gASV"}), "unknown tag", True),
    "two_tags": (_state("x", {"$array": 0, "$tuple": []}), "exactly one key", True),
    "array_used_twice": (_state("x", {"$array": 0}), "used twice", True),
    "array_out_of_range": (_state("x", {"$array": 10**6}), "out of range", True),
    "object_dtype": (lambda d, a: d["arrays"][0].__setitem__("dtype", "|O"), "needs a dtype", False),
    "big_endian": (lambda d, a: d["arrays"][0].__setitem__("dtype", ">f8"), "needs a dtype", False),
    "shape_too_big": (lambda d, a: d["arrays"][0].__setitem__("shape", [10**9]), "bytes promised", False),
    "unused_bytes": (
        lambda d, a: a.append(np.zeros(3)) or d["arrays"].append({"dtype": "<f8", "shape": [3]}),
        "not used",
        False,
    ),
    "unregistered_model": (lambda d, a: d["model"].__setitem__("name", "evil"), "not registered", True),
    "wrong_model_params": (
        lambda d, a: d["model"]["params"].__setitem__("exec", "x"),
        "unknown parameter",
        True,
    ),
    "layout": (lambda d, a: d.__setitem__("layout", 99), "layout", True),
}


@pytest.mark.parametrize("case", list(OTHER_CASES))
def test_crafted_state_is_refused(case: str, dt_file: Path, tmp_path: Path) -> None:
    edit, match, fix = OTHER_CASES[case]
    path = _crafted(dt_file, tmp_path, edit, fix_specs=fix)
    with pytest.raises(ModelFileError, match=match) as info:
        load_model(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_compressed_state_bomb_and_garbage(
    dt_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import framework.learning.user_models.state as st

    header, payload = read_model_file(dt_file)
    monkeypatch.setattr(st, "MAX_STATE_BYTES", 1000)
    path = write_model_file(tmp_path / "bomb.hrimodel", header, zlib.compress(b"\0" * 10**7))
    with pytest.raises(ModelFileError, match="more than the limit of 1000 bytes"):
        load_model(path)
    monkeypatch.undo()
    for bad, match in (
        (payload + b"junk", "follow the compressed state"),
        (payload[:-4], "truncated"),
        (b"not zlib", "not zlib data"),
        (zlib.compress(b'{"a": NaN}\n'), "NaN"),
        (zlib.compress(b"[" * 100_000 + b"]" * 100_000 + b"\n"), "nested too deeply"),
    ):
        path = write_model_file(tmp_path / "bad.hrimodel", header, bad)
        with pytest.raises(ModelFileError, match=match):
            load_model(path)


def test_knn_and_generator_states_are_checked(data: Any, tmp_path: Path) -> None:
    X, y = data.model_inputs(), data.y
    knn = save_model(make_user_model("knn").fit(X, y), tmp_path / "knn.hrimodel")
    header, payload = read_model_file(knn)

    def knn_case(edit: Any, match: str) -> None:
        doc, arrays = _open(payload)
        edit(doc["model"]["state"]["estimator_"]["$knn"], arrays)
        path = write_model_file(tmp_path / "k.hrimodel", header, _close(doc, arrays))
        with pytest.raises(ModelFileError, match=match):
            load_model(path)

    knn_case(lambda k, a: k["params"].__setitem__("n_neighbors", 0), "n_neighbors")
    knn_case(lambda k, a: k["params"].__setitem__("metric", {"$tuple": []}), "plain values")
    knn_case(lambda k, a: k["params"].__setitem__("algorithm", "pyfunc"), "cannot rebuild")
    knn_case(lambda k, a: a[k["X"]["$array"]].__setitem__((0, 0), np.inf), "finite")
    knn_case(lambda k, a: a[k["y"]["$array"]].__setitem__(0, 9), "label index")

    rnd = save_model(make_user_model("random").fit(X, y), tmp_path / "rnd.hrimodel")
    header, payload = read_model_file(rnd)
    for state, match in (
        ({"bit_generator": "MT19937"}, "PCG64"),
        (
            {"bit_generator": "PCG64", "state": {"state": 2**200, "inc": 1}, "has_uint32": 0, "uinteger": 0},
            "PCG64",
        ),
    ):
        doc, arrays = _open(payload)
        doc["model"]["state"]["rng_"] = {"$generator": state}
        path = write_model_file(tmp_path / "r.hrimodel", header, _close(doc, arrays))
        with pytest.raises(ModelFileError, match=match):
            load_model(path)


def test_one_rule_state_is_checked(data: Any, tmp_path: Path) -> None:
    path = save_model(make_user_model("one_rule").fit(data.model_inputs(), data.y), tmp_path / "r.hrimodel")
    header, payload = read_model_file(path)
    doc, arrays = _open(payload)
    doc["model"]["state"]["feature_"] = 99
    with pytest.raises(ModelFileError, match="feature_ 99"):
        load_model(write_model_file(tmp_path / "bad.hrimodel", header, _close(doc, arrays)))


def test_check_tree_finds_a_loop_that_misses_the_root() -> None:
    # 0 -> (1, 2) leaves; 3 -> (4, 5), 4 -> (3, 6): every node has one parent, 3 and 4 form a loop
    left = np.array([1, -1, -1, 4, 3, -1, -1])
    right = np.array([2, -1, -1, 5, 6, -1, -1])
    feature = np.array([0, -2, -2, 0, 0, -2, -2])
    with pytest.raises(StateError, match="not reachable from the root"):
        check_tree(left, right, feature, 38, "t")
    assert check_tree(np.array([1, -1, -1]), np.array([2, -1, -1]), np.array([5, -2, -2]), 38, "t") == 1
    assert check_tree(np.array([-1]), np.array([-1]), np.array([-2]), 38, "t") == 0


# -- third-party models -----------------------------------------------------------------------
class _PriorModel(UserModel):
    name = "test_state_prior"

    def __init__(self, smoothing: float = 1.0) -> None:
        self.smoothing = smoothing

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        counts = np.bincount(y, minlength=3) + self.smoothing
        self.prior_ = counts / counts.sum()

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return np.tile(self.prior_, (X.shape[0], 1))


class _OpaqueModel(_PriorModel):
    name = "test_state_opaque"

    def _fit(self, X: np.ndarray, y: np.ndarray, sample_weight: np.ndarray | None) -> None:
        super()._fit(X, y, sample_weight)
        self.helper_ = logging.getLogger("x")  # not plain data


@pytest.fixture
def plugins() -> Any:
    for cls in (_PriorModel, _OpaqueModel):
        register_user_model(cls)
    yield
    for cls in (_PriorModel, _OpaqueModel):
        USER_MODELS.unregister(cls.name)


def test_plugin_models_are_data_when_they_can_be(
    data: Any, tmp_path: Path, plugins: Any, caplog: pytest.LogCaptureFixture
) -> None:
    X, y = data.model_inputs(), data.y
    prior = _PriorModel().fit(X, y)
    path = save_model(prior, tmp_path / "prior.hrimodel")
    assert read_header(path)["payload_format"] == "hri-state"
    assert _bits(load_model(path).model.predict_proba(X)) == _bits(prior.predict_proba(X))
    with caplog.at_level(logging.WARNING):
        opaque = save_model(_OpaqueModel().fit(X, y), tmp_path / "opaque.hrimodel")
    assert "saving it as a pickle, which loads only when trusted (trust=True)" in caplog.text
    assert "--trust-model" not in caplog.text  # the library names no flag; the command line does
    assert read_header(opaque)["payload_format"] == "joblib"
    with pytest.raises(ModelFileError, match="a pickled model file .*plugin model.*refused"):
        load_model(opaque)
    assert load_model(opaque, trust=True).model.name == "test_state_opaque"


def test_hri_train_says_a_pickled_plugin_model_needs_the_trust_flag(
    data: Any, tmp_path: Path, plugins: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    from framework.cli.main import main
    from framework.learning.dataset import write_dataset

    write_dataset(data, tmp_path / "d.csv")
    for name, pickled in (("test_state_prior", False), ("test_state_opaque", True)):
        out = tmp_path / f"{name}.hrimodel"
        assert main(["train", "--data", str(tmp_path / "d.csv"), "--model", name, "--out", str(out)]) == 0
        warned = f"warning: {out} is a pickle (the model's state is not plain data); it loads only with"
        warned += " --trust-model"
        assert (warned in " ".join(capsys.readouterr().err.split())) is pickled


def test_work_sizing_parameters_are_bounded(data: Any, tmp_path: Path) -> None:
    """A crafted file must not make adaptation start a million threads or trees."""
    X, y = data.model_inputs(), data.y
    rf = save_model(make_user_model("rf", n_estimators=3).fit(X, y), tmp_path / "rf.hrimodel")
    header, payload = read_model_file(rf)
    doc, arrays = _open(payload)
    doc["model"]["params"]["n_jobs"] = 10**6
    with pytest.raises(ModelFileError, match="n_jobs = 1000000 is not an integer in -1..256"):
        load_model(write_model_file(tmp_path / "bad.hrimodel", header, _close(doc, arrays)))
    lgbm = save_model(make_user_model("lgbm", n_estimators=2).fit(X, y), tmp_path / "lgbm.hrimodel")
    header, payload = read_model_file(lgbm)
    bad = write_model_file(tmp_path / "bad2.hrimodel", {**header, "params": {"n_estimators": 10**9}}, payload)
    with pytest.raises(ModelFileError, match="n_estimators = 1000000000 is not an integer"):
        load_model(bad)

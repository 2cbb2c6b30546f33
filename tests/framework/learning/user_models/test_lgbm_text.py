"""LightGBM text models are checked before LightGBM or lleaves parses them (issue 11).

The probe edited real model files (values changed, ``tree_sizes`` and checksum recomputed): 8
of 14 variants made LightGBM loop forever, segfault, abort or read out of bounds, and
``hri compile-model`` (lleaves) segfaulted on the same files. Each variant is rebuilt here and
loaded in a subprocess with a timeout - through ``load_model``, ``hri run --model``,
``hri serve decision --model`` and ``hri compile-model`` - so that a regression fails the test
instead of killing pytest; each must be refused with one line naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from framework.core.errors import ModelFileError
from framework.learning.user_models import load_model, make_user_model, save_model
from framework.learning.user_models.lgbm_text import LightGBMTextError, validate_lightgbm_text
from tests.support.model_attacks import (
    LGBM_VARIANTS,
    edit_tree,
    read_model_file,
    resize,
    run_isolated,
    write_model_file,
)
from tests.support.paths import INTERVIEW

rng = np.random.default_rng(0)
X = rng.random((300, 38))
X[:, 37] = rng.integers(0, 14, 300)
Y = np.array(["bad", "neutral", "good"], dtype=object)[(X[:, 5] * 3).astype(int)]


def _check(text: str | bytes) -> str:
    return validate_lightgbm_text(text, n_features=38, n_classes=3)


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    model = make_user_model("lgbm", n_estimators=2, num_leaves=4).fit(X, Y)
    return save_model(model, tmp_path_factory.mktemp("lgbm") / "good.hrimodel")


@pytest.fixture(scope="module")
def model_text(model_file: Path) -> str:
    return read_model_file(model_file)[1].decode("ascii")


def _variant_file(model_file: Path, text: str | bytes, tmp_path: Path, name: str) -> Path:
    header, _ = read_model_file(model_file)
    payload = text if isinstance(text, bytes) else text.encode("ascii")
    return write_model_file(tmp_path / f"{name}.hrimodel", header, payload)


def test_real_models_pass(model_file: Path, model_text: str) -> None:
    assert _check(model_text) == model_text
    assert load_model(model_file).model.booster_.num_trees() == 6
    # a class absent from the training data: LightGBM writes single-leaf trees
    two = make_user_model("lgbm", n_estimators=3, num_leaves=4).fit(X, np.where(Y == "good", "bad", Y))
    text = two.booster_.model_to_string()
    assert "num_leaves=1\n" in text
    _check(text)


@pytest.mark.parametrize("name", list(LGBM_VARIANTS))
def test_variant_is_refused_by_the_validator(name: str, model_text: str) -> None:
    edited = LGBM_VARIANTS[name][1](model_text)
    assert edited != model_text
    with pytest.raises(LightGBMTextError) as info:
        _check(edited)
    assert "\n" not in str(info.value)


_CHILD = r"""
import contextlib, io, json, sys
from framework.core.errors import ModelFileError
from framework.learning.user_models import load_model
from framework.learning.user_models.compiled import lleaves_available

path, script = sys.argv[1], sys.argv[2]
out = {"lleaves": lleaves_available()}
try:
    load_model(path)
    out["load"] = None
except ModelFileError as exc:
    out["load"] = str(exc)
from framework.cli.main import main
for name, argv in [("run", ["run", script, "--model", path, "-q"]),
                   ("serve", ["serve", "decision", "--broker", "mqtt://127.0.0.1:9", "--model", path]),
                   ("compile", ["compile-model", path])]:
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        rc = main(argv)
    out[name] = {"rc": rc, "stderr": err.getvalue()}
print(json.dumps(out))
"""


def _one_line(stderr: str, path: Path) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"error: {path}: "), stderr
    return lines[0]


@pytest.mark.timeout(600)
@pytest.mark.parametrize("name", list(LGBM_VARIANTS))
def test_variant_is_refused_everywhere_in_a_subprocess(
    name: str, model_file: Path, model_text: str, tmp_path: Path
) -> None:
    path = _variant_file(model_file, LGBM_VARIANTS[name][1](model_text), tmp_path, name)
    script = INTERVIEW
    out: dict[str, Any] = run_isolated(_CHILD, str(path), str(script), timeout=120)
    assert out["load"] is not None and out["load"].startswith(f"{path}: "), out
    assert "\n" not in out["load"]
    for command in ("run", "serve", "compile"):
        res = out[command]
        if command == "compile" and not out["lleaves"]:
            continue
        assert res["rc"] == 2, (command, res)
        _one_line(res["stderr"], path)


def test_header_and_checksum_valid_but_crafted_payload(
    model_file: Path, model_text: str, tmp_path: Path
) -> None:
    crafted = model_text
    for tree in (1, 4):  # both trees of class 1
        crafted = edit_tree(crafted, tree, "leaf_value", lambda v: ["1e+308"] * len(v))
    _check(crafted)  # finite, well-formed, structurally sound: LightGBM may parse it
    path = _variant_file(model_file, crafted, tmp_path, "huge_leaves")
    # but the raw scores overflow to inf and the softmax gives NaN: the probabilities check
    # refuses the model at load (its probe rows), before any decision uses it
    with pytest.raises(ModelFileError, match=r"huge_leaves\.hrimodel: invalid model file, refused: .*finite"):
        load_model(path)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t.replace("[machines: ]", "[machines: 10.0.0.1:12400,10.0.0.2:12400]"), r"\[machines"),
        (lambda t: t.replace("[num_machines: 1]", "[num_machines: 2]"), "num_machines"),
        (
            lambda t: t.replace("[forcedsplits_filename: ]", "[forcedsplits_filename: /etc/passwd]"),
            "forcedsplits_filename",
        ),
        (
            lambda t: t.replace("end of parameters\n", "end of parameters\n\nparser:\n{}\nend of parser\n"),
            "got 'parser:'",
        ),
        (lambda t: edit_tree(t, 0, "leaf_value", lambda v: ["inf"] + v[1:]), "not a number"),
        (lambda t: edit_tree(t, 0, "leaf_value", lambda v: ["1e+999"] + v[1:]), "not a finite number"),
        (lambda t: edit_tree(t, 0, "threshold", lambda v: ["1_0"] + v[1:]), "not a number"),
        (lambda t: edit_tree(t, 0, "left_child", lambda v: ["1 "] + v[1:]), "'' is not an integer"),
        (lambda t: edit_tree(t, 0, "leaf_weight", lambda v: ["1 "] + v[1:]), "empty value"),
        (lambda t: resize(t.replace("num_cat=0\n", "num_cat=0\nnum_cat=0\n", 1)), "keys repeated"),
        (lambda t: resize(t.replace("is_linear=0\n", "is_linear=1\n", 1)), "linear trees"),
        (lambda t: resize(t.replace("shrinkage=1\n", "shrinkage=1\nleaf_const=0\n", 1)), "unexpected key"),
        (lambda t: t.replace("version=v4", "version=v3"), "version"),
        (
            lambda t: t.replace("objective=multiclass num_class:3", "objective=multiclass num_class:7"),
            "objective",
        ),
        (lambda t: t.replace("label_index=0\n", "label_index=0\naverage_output\n"), "unexpected line"),
        (lambda t: t.replace("\n", "\r\n", 3), "control character"),
        (lambda t: t.replace("Column_3", "Column_\u00e93", 1), "non-ASCII"),
        (lambda t: t[: t.index("end of trees")], "end of trees"),
        (lambda t: t + "more\n", "unexpected line"),
        (lambda t: "tree\nversion=v4\n", "no trees"),
        (lambda t: "not a model", "not a LightGBM text model"),
    ],
)
def test_other_edits_are_refused(model_text: str, edit: Any, match: str) -> None:
    with pytest.raises(LightGBMTextError, match=match):
        _check(edit(model_text))


def test_limits(model_text: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import framework.learning.user_models.lgbm_text as lt

    monkeypatch.setattr(lt, "MAX_TREES", 3)
    with pytest.raises(LightGBMTextError, match="6 trees, more than the limit of 3"):
        _check(model_text)
    monkeypatch.setattr(lt, "MAX_TREES", 30_000)
    monkeypatch.setattr(lt, "MAX_TOTAL_LEAVES", 10)
    with pytest.raises(LightGBMTextError, match="more than 10 leaves"):
        _check(model_text)
    monkeypatch.setattr(lt, "MAX_TEXT_BYTES", 100)
    with pytest.raises(LightGBMTextError, match="more than the limit of 100"):
        _check(model_text)


def test_refit_never_sees_file_or_network_parameters(model_file: Path) -> None:
    booster = load_model(model_file).model.booster_
    for key in (
        "machines",
        "num_machines",
        "local_listen_port",
        "data",
        "valid",
        "forcedsplits_filename",
        "machine_list_filename",
        "parser_config_file",
    ):
        assert key not in booster.params
    assert booster.params["num_class"] == 3


def test_compiled_from_text_checks_the_text(model_text: str) -> None:
    from framework.learning.user_models.compiled import CompiledLightGBM

    bad = LGBM_VARIANTS["child_out_of_range"][1](model_text)
    assert isinstance(bad, str)
    with pytest.raises(LightGBMTextError, match="out of range"):
        CompiledLightGBM.from_model_text(bad, compile=False)

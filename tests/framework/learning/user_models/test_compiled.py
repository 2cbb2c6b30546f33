"""LightGBM compiled with lleaves: the same probabilities as LightGBM, a safe on-disk cache,
and MPC runs that are byte-identical with and without it."""

from __future__ import annotations

import json
import logging
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from framework.cli.main import main
from framework.core.errors import ConfigError
from framework.learning.training import train_model
from framework.learning.user_models import UserModel, save_model
from framework.learning.user_models import compiled as compiled_mod
from framework.learning.user_models.compiled import CompiledLightGBM, CompileOptions, lightgbm_softmax
from tests.support.model_data import small_dataset
from tests.support.paths import INTERVIEW

pytest.importorskip("lleaves")


@pytest.fixture(scope="module")
def small() -> tuple[UserModel, np.ndarray, dict[str, Any]]:
    ds = small_dataset(120, seed=2)
    result = train_model(ds, "lgbm", {"n_estimators": 20}, seed=0, test_size=None)
    model = result.model
    rng = np.random.default_rng(0)
    X = ds.model_inputs()
    X = np.vstack([X, X + rng.normal(0, 0.05, X.shape)])  # off the training points too
    return model, X, result.metadata


def test_probabilities_equal_lightgbm_bit_for_bit(small: Any, tmp_path: Path) -> None:
    model, X, _ = small
    assert X.shape[0] > 2000
    c = CompiledLightGBM.for_model(model, cache_dir=tmp_path)  # lleaves' default 34-tree blocks
    assert c is not None and not c.from_cache and c.options.fblocksize == 34
    got, want = c.predict_proba(X), model.predict_proba(X)
    assert got.shape == (X.shape[0], 3)
    assert np.array_equal(got, want)  # exact, not just close
    assert np.array_equal(np.argmax(got, axis=1), np.argmax(want, axis=1))
    assert np.array_equal(c.predict_raw(X), model.booster_.predict(X, raw_score=True))
    assert np.array_equal(c.predict_proba(X[:14]), model.predict_proba(X[:14]))  # decision-sized
    assert c.predict_proba(X[:0]).shape == (0, 3)


def test_block_sums_are_what_would_differ_without_the_sequential_codegen(small: Any, tmp_path: Path) -> None:
    """The test above can fail: lleaves' own block summation rounds differently."""
    import lleaves

    model, X, _ = small
    path = tmp_path / "m.txt"
    path.write_text(model.booster_.model_to_string(), encoding="utf-8")
    plain = lleaves.Model(model_file=str(path))
    plain.compile(raw_score=True, finline=False, fblocksize=7)
    assert not np.array_equal(plain.predict(X, n_jobs=1), model.booster_.predict(X, raw_score=True))
    raw = model.booster_.predict(X, raw_score=True)
    assert np.array_equal(lightgbm_softmax(raw), model.predict_proba(X))
    numpy_softmax = np.exp(raw - raw.max(1, keepdims=True))
    numpy_softmax /= numpy_softmax.sum(1, keepdims=True)
    assert np.allclose(numpy_softmax, model.predict_proba(X), rtol=0, atol=1e-12)


def test_cache_is_reused_keyed_and_corrupt_entries_recompile(small: Any, tmp_path: Path) -> None:
    model, X, _ = small
    want = model.predict_proba(X)
    assert CompiledLightGBM.for_model(model, cache_dir=tmp_path, compile=False) is None
    first = CompiledLightGBM.for_model(model, cache_dir=tmp_path)
    assert first is not None
    obj, meta = tmp_path / f"{first.key}.o", tmp_path / f"{first.key}.json"
    info = json.loads(meta.read_text())
    assert info["sequential_blocks"] is True and info["versions"]["llvmlite"] < "0.45"
    assert CompiledLightGBM.is_cached(model, cache_dir=tmp_path)
    again = CompiledLightGBM.for_model(model, cache_dir=tmp_path, compile=False)
    assert again is not None and again.from_cache and again.key == first.key
    assert np.array_equal(again.predict_proba(X), want)
    other = CompiledLightGBM.for_model(model, cache_dir=tmp_path, options=CompileOptions(fblocksize=5))
    assert other is not None and other.key != first.key  # options are part of the key
    for damage in (
        lambda: obj.write_bytes(obj.read_bytes()[:1000]),  # truncated object
        lambda: obj.write_bytes(b"\0" * int(info["size"])),  # garbage, right size
        lambda: meta.write_text("{not json"),
    ):  # broken metadata
        damage()
        assert CompiledLightGBM.for_model(model, cache_dir=tmp_path, compile=False) is None
        fixed = CompiledLightGBM.for_model(model, cache_dir=tmp_path)
        assert fixed is not None and not fixed.from_cache
        assert np.array_equal(fixed.predict_proba(X), want)
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".model.*"))


def test_a_cached_model_is_loaded_once_per_process_until_its_files_change(small: Any, tmp_path: Path) -> None:
    model, X, _ = small
    assert CompiledLightGBM.for_model(model, cache_dir=tmp_path) is not None  # compiles
    loaded = CompiledLightGBM.for_model(model, cache_dir=tmp_path)
    assert loaded is not None and loaded.from_cache
    assert CompiledLightGBM.for_model(model, cache_dir=tmp_path) is loaded  # no second load
    assert CompiledLightGBM.for_model(model, cache_dir=tmp_path / "other") is not loaded
    obj = tmp_path / f"{loaded.key}.o"
    obj.write_bytes(b"\0" * obj.stat().st_size)  # same size, new content: checked again
    assert CompiledLightGBM.for_model(model, cache_dir=tmp_path, compile=False) is None
    again = CompiledLightGBM.for_model(model, cache_dir=tmp_path)
    assert again is not None and again is not loaded
    assert np.array_equal(again.predict_proba(X), model.predict_proba(X))


def test_without_lleaves_lightgbm_predicts(small: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from framework.decision import mpc as mpc_mod
    from framework.decision.mpc import MPCDecision

    model, X, _ = small
    monkeypatch.setattr(compiled_mod, "lleaves_available", lambda: False)
    monkeypatch.setattr(mpc_mod, "lleaves_available", lambda: False)  # where the MPC looks it up
    assert CompiledLightGBM.for_model(model) is None
    with pytest.raises(ConfigError, match="option 'compiled' must be one of"):
        MPCDecision(model=model, compiled="sometimes")
    mpc = MPCDecision(model=model, compiled="always")
    assert mpc.predictor is model


def test_job_interview_logs_are_byte_identical_compiled_or_not(
    small: Any, tmp_path: Path, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HRI_DATA_DIR", str(tmp_path / "data"))
    model, _, meta = small
    path = save_model(model, tmp_path / "small.hrimodel", meta)
    logs = {}
    caplog.set_level(logging.INFO, logger="framework.decision.mpc")
    for mode in ("never", "always", "auto"):
        logs[mode] = tmp_path / f"{mode}.jsonl"
        args = [
            "run",
            str(INTERVIEW),
            "--model",
            str(path),
            "--seed",
            "5",
            "--talks",
            "2",
            "--adapt",
            "--horizon",
            "2",
            "--log",
            str(logs[mode]),
            "-q",
            "--decision-option",
            f"compiled={mode}",
        ]
        assert main(args) == 0
    used = [r.getMessage() for r in caplog.records if "MPC scores with" in r.getMessage()]
    assert len(used) == 4  # always: the model and the 2 adapted ones; auto: the model, from the cache
    assert "cached" in used[-1]
    assert logs["always"].read_bytes() == logs["never"].read_bytes()
    assert logs["auto"].read_bytes() == logs["never"].read_bytes()


def test_same_seed_same_log_whether_the_compiled_cache_is_cold_or_warm(
    small: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The first run with a fresh data dir starts the background compile and says so on the
    terminal, not in the event log: its log is the same bytes as a later run's (from the cache)."""
    monkeypatch.setenv("HRI_DATA_DIR", str(tmp_path / "data"))
    model, _, meta = small
    path = save_model(model, tmp_path / "small.hrimodel", meta)
    started: list[Path] = []

    def start_compiling(model_path: str | Path) -> Path:  # the process itself is not needed here
        started.append(Path(model_path))
        return tmp_path / "data" / "compiled" / "background.log"

    from framework.decision import mpc as mpc_mod

    monkeypatch.setattr(mpc_mod, "compile_in_background", start_compiling)  # where the MPC looks it up
    logs = [tmp_path / "cold.jsonl", tmp_path / "warm.jsonl"]
    run = ["run", str(INTERVIEW), "--model", str(path), "--seed", "3", "-q"]
    assert main([*run, "--log", str(logs[0])]) == 0
    assert started == [path]
    assert "compiling the model's trees with lleaves in the background" in capsys.readouterr().err
    assert main(["compile-model", str(path)]) == 0  # what the background process does
    assert main([*run, "--log", str(logs[1])]) == 0
    assert started == [path]  # the second run scores with the cached compiled trees
    assert "in the background" not in capsys.readouterr().err
    assert logs[0].read_bytes() == logs[1].read_bytes()


def test_compile_model_command(
    small: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("HRI_DATA_DIR", str(tmp_path / "data"))
    model, _, meta = small
    path = save_model(model, tmp_path / "small.hrimodel", meta)
    assert not compiled_mod.compile_in_background(path)  # 60 trees: not worth a background compile
    assert main(["compile-model", str(path)]) == 0
    assert "compiled in" in capsys.readouterr().err
    assert CompiledLightGBM.is_cached(model)  # in data_dir()/compiled
    assert main(["compile-model", str(path)]) == 0
    assert "already compiled" in capsys.readouterr().err
    ds = small_dataset(120, seed=2)
    dt = train_model(ds, "dt", {}, seed=0, test_size=None, transition=False)
    dt_path = save_model(dt.model, tmp_path / "dt.hrimodel", dt.metadata)
    assert main(["compile-model", str(dt_path)]) == 2
    assert "only LightGBM models compile" in capsys.readouterr().err


class _Started:
    """Stands in for ``subprocess.Popen`` in :func:`compile_in_background`: records each call
    and starts the real process only with ``real=True``."""

    def __init__(self, real: bool = False) -> None:
        self.real = real
        self.calls: list[tuple[list[str], dict[str, Any]]] = []
        self.procs: list[subprocess.Popen[bytes]] = []

    def __call__(self, argv: list[str], **kwargs: Any) -> Any:
        self.calls.append((argv, kwargs))
        if self.real:
            self.procs.append(_REAL_POPEN(argv, **kwargs))
            return self.procs[-1]
        return None


_REAL_POPEN = subprocess.Popen


def test_the_background_compile_runs_apart_on_one_thread(
    small: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The child that compiles in the background: its own session, no terminal input, one thread
    in every numeric library, its output in ``compiled/background.log``."""
    monkeypatch.setenv("HRI_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("HRI_BACKGROUND_COMPILE", raising=False)
    model, _, meta = small
    path = save_model(model, tmp_path / "small.hrimodel", meta)
    started = _Started()
    monkeypatch.setattr(subprocess, "Popen", started)
    log_path = compiled_mod.compile_in_background(path, min_trees=0)
    assert log_path == compiled_mod.compiled_cache_dir() / "background.log"
    [(argv, kwargs)] = started.calls
    assert argv[-3:] == ["compile-model", str(path.resolve()), "--background"]
    assert kwargs["start_new_session"] and kwargs["stdin"] == subprocess.DEVNULL
    env = kwargs["env"]
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        assert env[var] == "1"
    monkeypatch.setenv("HRI_BACKGROUND_COMPILE", "0")
    assert compiled_mod.compile_in_background(path, min_trees=0) is None
    assert len(started.calls) == 1


def test_compile_model_background_lowers_its_priority_to_one_core(
    small: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os

    monkeypatch.setenv("HRI_DATA_DIR", str(tmp_path / "data"))
    model, _, meta = small
    path = save_model(model, tmp_path / "small.hrimodel", meta)
    niced: list[int] = []
    pinned: list[set[int]] = []
    monkeypatch.setattr(os, "nice", lambda n: niced.append(n) or n)
    monkeypatch.setattr(os, "sched_setaffinity", lambda pid, cpus: pinned.append(set(cpus)), raising=False)
    assert main(["compile-model", str(path), "--background"]) == 0
    assert niced == [19]
    assert all(len(cpus) == 1 for cpus in pinned) and len(pinned) == (hasattr(os, "sched_getaffinity"))
    assert CompiledLightGBM.is_cached(model)


def test_a_background_compile_is_announced_and_leaves_no_lock_file(
    small: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run whose model is not compiled yet says that it compiles it in the background and where
    the log is; the real child then compiles it and leaves the cache without lock files."""
    monkeypatch.setenv("HRI_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("HRI_BACKGROUND_COMPILE", raising=False)
    model, _, meta = small
    path = save_model(model, tmp_path / "small.hrimodel", meta)
    started = _Started(real=True)
    monkeypatch.setattr(subprocess, "Popen", started)
    from framework.decision import mpc as mpc_mod

    real = compiled_mod.compile_in_background
    monkeypatch.setattr(mpc_mod, "compile_in_background", lambda p: real(p, min_trees=0))  # the MPC's name
    try:
        assert main(["run", str(INTERVIEW), "--model", str(path), "--seed", "1", "--horizon", "2"]) == 0
        out = capsys.readouterr().err  # the run's reporter: the terminal, not the event log
        log_path = compiled_mod.compiled_cache_dir() / "background.log"
        assert "compiling the model's trees with lleaves in the background" in out
        assert str(log_path) in " ".join(out.split())  # whatever the line breaks
        [child] = started.procs
        assert child.wait(timeout=600) == 0, log_path.read_text()
    finally:
        for p in started.procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=30)
    assert CompiledLightGBM.is_cached(model)
    assert not list(compiled_mod.compiled_cache_dir().glob("*.lock")), list(
        compiled_mod.compiled_cache_dir().iterdir()
    )

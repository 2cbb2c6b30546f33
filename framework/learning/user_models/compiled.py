"""LightGBM user models compiled to machine code with lleaves, cached on disk.

The paper's LightGBM model is 1,500 trees (500 rounds x 3 classes) of 80 leaves; walking them
through LightGBM's C API costs ~1.3 ms for the 14 candidates of one decision on this machine.
`lleaves <https://github.com/siboehm/lleaves>`_ compiles the trees with LLVM into one native
function (~0.5 ms for the same 14 rows). :class:`CompiledLightGBM` wraps that function as a
predictor with ``predict_proba(X)`` in ``LABELS`` order and **the same numbers as LightGBM,
bit for bit**:

* the trees are compiled to raw scores (``raw_score=True``) and summed in LightGBM's order
  (tree by tree, one running sum per class). lleaves cache-blocks the trees (``fblocksize``
  trees per pass over the rows, which keeps their code in the CPU caches) and adds the block
  sums at the end, which rounds differently (1e-14). We therefore generate the block code with
  the running sum carried from block to block (:func:`_sequential_blocks`, a two-line change
  of lleaves' code generator applied while compiling; if lleaves' code changes, the blocks are
  turned off instead, which is exact and ~1.5x slower);
* the softmax is LightGBM's (``Common::Softmax``: subtract the maximum, ``exp`` with the C
  library's ``exp`` - :func:`math.exp`, not NumPy's vectorised one, which differs in the last
  bit for ~3% of values - sum in class order, divide).

Every compiled model is checked against the booster on probe rows (raw scores must be equal)
before it is used.

**Cache.** Compiling the paper's model takes ~45 s (with ``finline=False``; lleaves' default
inlining ran for >11 minutes and 9 GB). The object code is cached in
``framework.core.paths.data_dir()/compiled/`` under a key that is the SHA-256 of the model
text, the lleaves and llvmlite versions, the compile options and the host CPU (name and
features: the code is specialised for it). ``<key>.o`` is the object code, ``<key>.json`` its
size, SHA-256 and what it was compiled from; both are written to temporary names and renamed
into place (the ``.json`` last), so a reader sees a complete entry or none. An entry that is
incomplete, fails its checksum or the probe check is compiled again, never a crash. Compiles
of the same key are serialised by a file lock.

lleaves needs ``llvmlite<0.45``. Without lleaves, :meth:`CompiledLightGBM.for_model` returns
None and callers keep LightGBM's own predict (:func:`lleaves_available`).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import importlib.metadata
import inspect
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import lightgbm as lgb
import numpy as np

from framework.core.files import atomic_write
from framework.core.locks import file_lock
from framework.core.paths import data_dir
from framework.interaction.features import LABELS, MODEL_INPUT_NAMES
from framework.learning.user_models.base import N_LABELS, as_inputs
from framework.learning.user_models.files import read_header
from framework.learning.user_models.lgbm_text import validate_lightgbm_text

log = logging.getLogger(__name__)

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)
#: The code generator is patched for the duration of one compile: one compile at a time.
_CODEGEN_LOCK = threading.Lock()
#: booster -> ((cache folder, options), cache entry stamp, its compiled version) in this
#: process: once loaded from the cache, a further :meth:`CompiledLightGBM.for_model` on the same
#: fitted model (e.g. one MPC module per talk) neither re-serialises the model nor reloads its
#: object code, as long as the entry's files are unchanged (size and mtime); otherwise the
#: entry is checked again. Weak: it dies with the booster.
_LOADED: weakref.WeakKeyDictionary[
    Any, tuple[tuple[str, CompileOptions], tuple[int, ...], CompiledLightGBM]
] = weakref.WeakKeyDictionary()


def _entry_stamp(compiled: CompiledLightGBM) -> tuple[int, ...] | None:
    """Size and mtime of a compiled model's cache files; None if they are gone."""
    if compiled.cache_path is None:
        return None
    try:
        stats = [p.stat() for p in (compiled.cache_path, compiled.cache_path.with_suffix(".json"))]
    except OSError:
        return None
    return tuple(v for st in stats for v in (st.st_size, st.st_mtime_ns))


def lleaves_available() -> bool:
    """Whether lleaves (and a compatible llvmlite) can be imported."""
    try:
        # optional: lleaves and llvmlite (this checks whether they import)
        import lleaves  # noqa: F401
        import llvmlite.binding  # noqa: F401  (optional, as above)
    except Exception:  # noqa: BLE001 - any import failure means: not available
        return False
    return True


def compiled_cache_dir() -> Path:
    """Where compiled models are cached: ``data_dir()/compiled``."""
    return data_dir() / "compiled"


@dataclass(frozen=True)
class CompileOptions:
    """lleaves compile options (part of the cache key). ``fblocksize``: trees per cache block
    (34 is lleaves' default; ``0`` = all trees in one block); ``finline=True`` is impractical for
    large forests (see module docs)."""

    fblocksize: int = 34
    fcodemodel: str = "large"
    finline: bool = False


def _versions() -> dict[str, str]:
    return {pkg: importlib.metadata.version(pkg) for pkg in ("lleaves", "llvmlite")}


def _host_cpu() -> str:
    import llvmlite.binding as llvm  # optional: llvmlite, only to compile

    llvm.initialize()
    llvm.initialize_native_target()
    try:
        features = llvm.get_host_cpu_features().flatten()
    except RuntimeError:
        features = ""
    return f"{llvm.get_host_cpu_name()}:{features}"


def cache_key(model_text: str, options: CompileOptions) -> str:
    """SHA-256 over the model text, lleaves/llvmlite versions, options and host CPU."""
    h = hashlib.sha256(model_text.encode("utf-8"))
    extra = {
        "versions": _versions(),
        "options": asdict(options),
        "cpu": _host_cpu(),
        "codegen": "raw-sequential-v1",
    }
    h.update(json.dumps(extra, sort_keys=True).encode("utf-8"))
    return h.hexdigest()


# -- exact summation across cache blocks --------------------------------------------------------
_INIT = "    results = [get_fdtype_const(0.0, use_fp64) for _ in range(forest.n_classes)]\n"
_INIT_NEW = (
    "    res_idx = builder.mul(lconst(forest.n_classes), loop_iter_reg)\n"
    "    results = ([builder.load(builder.gep(out_arr, (builder.add(res_idx, lconst(c)),)))\n"
    "                for c in range(forest.n_classes)] if instr_block_idx > 0 else\n"
    "               [get_fdtype_const(0.0, use_fp64) for _ in range(forest.n_classes)])\n"
)
_ADD = "    if instr_block_idx > 0:\n        results = [\n"
_ADD_NEW = "    if False:  # the running sum was carried in\n        results = [\n"


def _sequential_blocks() -> Any:
    """lleaves' ``_populate_instruction_block`` changed so that every block starts from the
    sums of the blocks before it (one running sum per class, as LightGBM adds its trees)
    instead of adding block sums at the end; None if lleaves' source is not the expected one."""
    from lleaves.compiler.codegen import codegen  # optional: lleaves, only to compile

    try:
        src = inspect.getsource(codegen._populate_instruction_block)
    except (AttributeError, OSError, TypeError):
        return None
    if src.count(_INIT) != 1 or src.count(_ADD) != 1:
        return None
    namespace: dict[str, Any] = {}
    exec(
        compile(
            src.replace(_INIT, _INIT_NEW).replace(_ADD, _ADD_NEW),  # noqa: S102
            codegen.__file__,
            "exec",
        ),
        codegen.__dict__,
        namespace,
    )
    return namespace["_populate_instruction_block"]


@contextlib.contextmanager
def _patched_codegen(enabled: bool) -> Iterator[bool]:
    """Use :func:`_sequential_blocks` while compiling; yields whether it is in effect."""
    with _CODEGEN_LOCK:
        if not enabled:
            yield False
            return
        from lleaves.compiler.codegen import codegen  # optional: lleaves, only to compile

        patched = _sequential_blocks()
        if patched is None:
            yield False
            return
        original = codegen._populate_instruction_block
        codegen._populate_instruction_block = patched
        try:
            yield True
        finally:
            codegen._populate_instruction_block = original


def lightgbm_softmax(raw: np.ndarray) -> np.ndarray:
    """LightGBM's multiclass softmax, bit for bit: ``exp(x - max)`` with the C library's exp,
    summed in class order, each divided by the sum."""
    raw = np.asarray(raw, dtype=np.float64)
    if raw.shape[0] == 0:
        return raw.copy()
    shifted = raw - raw.max(axis=1, keepdims=True)
    e = np.fromiter(map(math.exp, shifted.ravel().tolist()), dtype=np.float64, count=shifted.size).reshape(
        shifted.shape
    )
    total = e[:, 0].copy()
    for k in range(1, e.shape[1]):
        total += e[:, k]
    return np.asarray(e / total[:, None])


class CompiledLightGBM:
    """A LightGBM booster compiled with lleaves: ``predict_proba(X)`` equal to the booster's.

    Build one with :meth:`for_model` (from a fitted ``LightGBMModel``) or
    :meth:`from_model_text`. ``compile_s`` is the compile time of this process (0 when the
    object code came from the cache, see ``from_cache``).
    """

    name = "lgbm"

    def __init__(
        self,
        llm: Any,
        *,
        n_features: int,
        key: str,
        from_cache: bool,
        compile_s: float,
        options: CompileOptions,
        cache_path: Path | None,
    ) -> None:
        self._llm = llm  # keeps the execution engine (the machine code) alive
        self._fn = getattr(llm, "_c_entry_func", None)
        self.n_features_in_ = n_features
        self.classes_ = np.array(LABELS)
        self.key = key
        self.from_cache = from_cache
        self.compile_s = compile_s
        self.options = options
        self.cache_path = cache_path

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def for_model(
        cls,
        model: Any,
        *,
        compile: bool = True,
        cache_dir: str | Path | None = None,
        options: CompileOptions | None = None,
        wait: bool = True,
    ) -> CompiledLightGBM | None:
        """The compiled version of a fitted LightGBM user model (anything with a ``booster_``).

        ``compile=False``: only from the cache (None if it is not cached). None as well when
        lleaves is not importable, the compiled code does not reproduce the booster, or
        ``wait`` is False and another process is compiling the same model."""
        booster = getattr(model, "booster_", None)
        if booster is None:
            raise TypeError(f"{type(model).__name__} has no LightGBM booster to compile")
        if not lleaves_available():
            log.warning("lleaves is not importable: LightGBM predicts with its own code")
            return None
        memo_key = (
            str(cache_dir) if cache_dir is not None else str(compiled_cache_dir()),
            options or CompileOptions(),
        )
        known = _LOADED.get(booster)
        if known is not None and known[0] == memo_key and known[1] == _entry_stamp(known[2]):
            return known[2]
        compiled = cls.from_model_text(
            str(booster.model_to_string()),
            booster=booster,
            compile=compile,
            cache_dir=cache_dir,
            options=options,
            wait=wait,
        )
        stamp = _entry_stamp(compiled) if compiled is not None and compiled.from_cache else None
        if compiled is not None and stamp is not None:
            _LOADED[booster] = (memo_key, stamp, compiled)
        return compiled

    @classmethod
    def is_cached(
        cls, model: Any, *, cache_dir: str | Path | None = None, options: CompileOptions | None = None
    ) -> bool:
        """Whether a complete cache entry exists for this model (cheap check, no loading)."""
        if not lleaves_available() or getattr(model, "booster_", None) is None:
            return False
        opts = options or CompileOptions()
        key = cache_key(str(model.booster_.model_to_string()), opts)
        folder = Path(cache_dir) if cache_dir is not None else compiled_cache_dir()
        return (folder / f"{key}.json").is_file() and (folder / f"{key}.o").is_file()

    @classmethod
    def from_model_text(
        cls,
        model_text: str,
        *,
        booster: Any = None,
        compile: bool = True,
        cache_dir: str | Path | None = None,
        options: CompileOptions | None = None,
        wait: bool = True,
    ) -> CompiledLightGBM | None:
        """Compile (or load from the cache) a LightGBM model given as its text.

        Text that does not come with its ``booster`` is checked first
        (:func:`framework.learning.user_models.lgbm_text.validate_lightgbm_text`: LightGBM and lleaves
        must never parse an unchecked model; raises its ``ValueError``)."""
        if booster is None:
            validate_lightgbm_text(model_text, n_features=len(MODEL_INPUT_NAMES), n_classes=N_LABELS)
        opts = options or CompileOptions()
        folder = Path(cache_dir) if cache_dir is not None else compiled_cache_dir()
        key = cache_key(model_text, opts)
        obj, meta = folder / f"{key}.o", folder / f"{key}.json"
        if not compile and not meta.is_file():
            return None
        booster = booster if booster is not None else lgb.Booster(model_str=model_text)
        if booster.num_model_per_iteration() != N_LABELS:
            raise ValueError(
                f"expected a {N_LABELS}-class LightGBM model, got {booster.num_model_per_iteration()} classes"
            )
        n_features = int(booster.num_feature())
        probe = cls._probe_rows(booster, n_features)
        expected = np.asarray(booster.predict(probe, raw_score=True, num_threads=1))
        loaded = cls._load(model_text, obj, meta, opts, folder) if meta.is_file() else None
        if loaded is not None and cls._agrees(loaded, probe, expected):
            return cls(
                loaded,
                n_features=n_features,
                key=key,
                from_cache=True,
                compile_s=0.0,
                options=opts,
                cache_path=obj,
            )
        if loaded is not None:
            log.warning("compiled model %s does not reproduce its booster: compiling again", obj)
        if not compile:
            return None
        with file_lock(folder / f".{key}.lock", wait=wait) as locked:
            if not locked:
                return None
            if meta.is_file():  # someone else compiled it while we waited
                loaded = cls._load(model_text, obj, meta, opts, folder)
                if loaded is not None and cls._agrees(loaded, probe, expected):
                    return cls(
                        loaded,
                        n_features=n_features,
                        key=key,
                        from_cache=True,
                        compile_s=0.0,
                        options=opts,
                        cache_path=obj,
                    )
            meta.unlink(missing_ok=True)
            t0 = time.perf_counter()
            llm, exact_blocks = cls._compile(model_text, obj, opts, folder)
            compile_s = time.perf_counter() - t0
            if not cls._agrees(llm, probe, expected):
                obj.unlink(missing_ok=True)
                log.warning(
                    "lleaves' compiled model does not reproduce LightGBM's raw scores: "
                    "LightGBM predicts with its own code"
                )
                return None
            data = obj.read_bytes()
            info = {
                "key": key,
                "size": len(data),
                "sha256": hashlib.sha256(data).hexdigest(),
                "model_sha256": hashlib.sha256(model_text.encode("utf-8")).hexdigest(),
                "versions": _versions(),
                "options": asdict(opts),
                "compile_s": round(compile_s, 3),
                "sequential_blocks": exact_blocks,
                "trees": int(booster.num_trees()),
            }
            atomic_write(meta, json.dumps(info, sort_keys=True, indent=1).encode("utf-8"))
        return cls(
            llm,
            n_features=n_features,
            key=key,
            from_cache=False,
            compile_s=compile_s,
            options=opts,
            cache_path=obj,
        )

    @staticmethod
    def _lleaves_model(model_text: str, folder: Path) -> tuple[Any, Path]:
        import lleaves  # optional: lleaves, only to compile

        folder.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".model.", suffix=".txt", dir=folder)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(model_text)
        return lleaves.Model(model_file=name), Path(name)

    @classmethod
    def _compile(cls, model_text: str, obj: Path, opts: CompileOptions, folder: Path) -> tuple[Any, bool]:
        llm, text_path = cls._lleaves_model(model_text, folder)
        tmp_obj = folder / f".{obj.name}.{os.getpid()}.{threading.get_ident()}.tmp"
        tmp_obj.unlink(missing_ok=True)
        try:
            with _patched_codegen(opts.fblocksize > 0) as exact_blocks:
                blocksize = opts.fblocksize if exact_blocks else 0
                llm.compile(
                    cache=str(tmp_obj),
                    raw_score=True,
                    fblocksize=blocksize or max(1, llm.num_trees()),
                    fcodemodel=opts.fcodemodel,
                    finline=opts.finline,
                )
            os.replace(tmp_obj, obj)
        finally:
            tmp_obj.unlink(missing_ok=True)
            text_path.unlink(missing_ok=True)
        return llm, exact_blocks

    @classmethod
    def _load(cls, model_text: str, obj: Path, meta: Path, opts: CompileOptions, folder: Path) -> Any:
        """The cached object code, or None if the entry is incomplete or corrupt."""
        try:
            info = json.loads(meta.read_text(encoding="utf-8"))
            data = obj.read_bytes()
            if len(data) != int(info["size"]) or hashlib.sha256(data).hexdigest() != info["sha256"]:
                raise ValueError("checksum mismatch")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            log.warning("compiled-model cache entry %s is unusable (%s): compiling again", obj, exc)
            return None
        llm, text_path = cls._lleaves_model(model_text, folder)
        try:
            llm.compile(cache=str(obj), raw_score=True, fcodemodel=opts.fcodemodel, finline=opts.finline)
        except Exception as exc:  # noqa: BLE001 - LLVM refusing the object: recompile
            log.warning("compiled-model cache entry %s failed to load (%s): compiling again", obj, exc)
            return None
        finally:
            text_path.unlink(missing_ok=True)
        return llm

    @staticmethod
    def _probe_rows(booster: Any, n_features: int) -> np.ndarray:
        """Rows that reach many leaves: every split threshold of the first trees, +-1 ulp."""
        rng = np.random.default_rng(0)
        thresholds: list[float] = []
        for tree in booster.dump_model(num_iteration=3)["tree_info"]:
            stack = [tree["tree_structure"]]
            while stack:
                node = stack.pop()
                if "threshold" in node:
                    thresholds.append(float(node["threshold"]))
                    stack.extend((node["left_child"], node["right_child"]))
        pool = np.array(thresholds or [0.0])
        pool = np.concatenate(
            [pool, np.nextafter(pool, np.inf), np.nextafter(pool, -np.inf), [0.0, 1.0, -1.0]]
        )
        return rng.choice(pool, size=(256, n_features))

    @staticmethod
    def _agrees(llm: Any, probe: np.ndarray, expected: np.ndarray) -> bool:
        try:
            got = llm.predict(probe, n_jobs=1)
        except Exception:  # noqa: BLE001 - a broken engine is a disagreement
            return False
        return bool(np.array_equal(np.asarray(got).reshape(expected.shape), expected))

    # -- prediction -------------------------------------------------------------------------
    def predict_raw(self, X: Any) -> np.ndarray:
        """Raw scores (n, 3), equal to ``booster.predict(X, raw_score=True)``."""
        Xa = np.ascontiguousarray(as_inputs(X, self.n_features_in_), dtype=np.float64)
        n = Xa.shape[0]
        if self._fn is None:  # lleaves' internals changed: its public predict
            return np.asarray(self._llm.predict(Xa, n_jobs=1), dtype=np.float64).reshape(n, N_LABELS)
        out = np.empty((n, N_LABELS), dtype=np.float64)
        if n:
            self._fn(Xa.ctypes.data_as(_DOUBLE_P), out.ctypes.data_as(_DOUBLE_P), 0, n)
        return out

    def predict_proba(self, X: Any) -> np.ndarray:
        """Probabilities of ``bad``, ``neutral``, ``good``, equal to LightGBM's."""
        return lightgbm_softmax(self.predict_raw(X))

    def predict(self, X: Any) -> np.ndarray:
        out: np.ndarray = self.classes_[np.argmax(self.predict_proba(X), axis=1)]
        return out

    def describe(self) -> str:
        src = "cached" if self.from_cache else f"compiled in {self.compile_s:.1f} s"
        return f"lgbm compiled with lleaves ({src}, key {self.key[:12]})"


#: Background compiles are started only for forests at least this large (smaller ones score
#: fast enough with LightGBM's own code; the paper's model has 1,500 trees).
BACKGROUND_MIN_TREES = 600


def compile_in_background(model_path: str | Path, *, min_trees: int = BACKGROUND_MIN_TREES) -> Path | None:
    """Start ``hri compile-model MODEL --background`` as a separate process that outlives this
    one, at the lowest CPU priority, on one core and one thread, so it never slows the run that
    started it; returns its log file (``compiled/background.log``). Skipped (None) for forests
    under ``min_trees`` trees, without lleaves, or when ``HRI_BACKGROUND_COMPILE=0``."""
    if os.environ.get("HRI_BACKGROUND_COMPILE", "1") == "0" or not lleaves_available():
        return None
    try:
        header = read_header(model_path)
        trees = int(header.get("params", {}).get("n_estimators", 0)) * N_LABELS
    except Exception:  # noqa: BLE001 - not worth failing a run for
        return None
    if header.get("model") != "lgbm" or trees < min_trees:
        return None
    folder = compiled_cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    log_path = folder / "background.log"
    one_thread = {
        k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
    }
    with log_path.open("ab") as logf:
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "framework.cli.main",
                "compile-model",
                str(Path(model_path).resolve()),
                "--background",
            ],
            stdin=subprocess.DEVNULL,
            stdout=logf,
            stderr=logf,
            start_new_session=True,
            close_fds=True,
            env={**os.environ, **one_thread},
        )
    log.info("compiling %s in the background for faster decisions in later runs", model_path)
    return log_path

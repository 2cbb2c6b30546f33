"""Independent experiment units through joblib, cached per unit so a run can resume.

An experiment *part* (e.g. "evaluate") is a list of independent :class:`Unit` s (e.g. "the
LightGBM model, simulated experiments 0-24"). :class:`Runner` executes the units that are not
cached yet with ``joblib.Parallel`` on the chosen backend and writes each finished unit's result
as one JSON file the moment it arrives:

    DIR/cache/<part>/<params-hash>/manifest.json    the part's parameters (what the hash covers)
    DIR/cache/<part>/<params-hash>/<unit-key>.json  one finished unit

Re-running with the same parameters reuses every finished unit (an interrupted run resumes
where it stopped); different parameters (counts, seed, ...) land in another hash folder, so a
cached result is never mixed with a different protocol. Files are written atomically
(temporary file + rename): a unit killed half-way leaves nothing behind.

Backends: ``loky`` (processes, the default), ``threading``, and ``dask`` (joblib's Dask backend
on a ``dask.distributed.Client`` connected to ``--scheduler ADDRESS``; without an address a
local cluster is started). Units exchange only small JSON results and file paths, so a Dask
cluster needs ``DIR`` on storage that every worker can read and write (a shared filesystem).

Results always come back in JSON form (what was written), so a fresh and a cached run return
exactly the same values.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from framework.core.errors import ConfigError
from framework.core.files import atomic_write
from framework.core.reporter import SILENT, Reporter
from framework.core.workers import worker_options

BACKENDS: tuple[str, ...] = ("loky", "threading", "dask")

UnitFn = Callable[..., dict[str, Any]]


@dataclass(frozen=True)
class Unit:
    """One independent piece of work: ``fn(**kwargs)`` returning a JSON-able dict.

    ``fn`` must be a module-level function (picklable for process and Dask workers); ``key`` is
    unique within its part and safe as a file name.
    """

    key: str
    fn: UnitFn
    kwargs: Mapping[str, Any] = field(default_factory=dict)


def to_json(obj: Any) -> Any:
    """The JSON round trip of ``obj`` (numpy scalars and arrays become numbers and lists)."""
    return json.loads(json.dumps(obj, default=_json_default))


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json_atomic(path: Path, obj: Any, *, sort_keys: bool = True) -> None:
    """Write ``obj`` as JSON to ``path`` atomically (never a half-written file); ``sort_keys=False``
    keeps the order of every mapping (for data whose order means something)."""
    atomic_write(
        path, json.dumps(obj, default=_json_default, sort_keys=sort_keys, indent=1) + "\n", fsync=False
    )


def params_hash(params: Mapping[str, Any]) -> str:
    blob = json.dumps(to_json(dict(params)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


class PartCache:
    """The cache folder of one part with one set of parameters."""

    def __init__(self, out: Path, part: str, params: Mapping[str, Any]) -> None:
        self.part = part
        self.params = to_json(dict(params))
        self.hash = params_hash(self.params)
        self.dir = Path(out) / "cache" / part / self.hash
        self.manifest_path = self.dir / "manifest.json"

    def open(self) -> None:
        if self.manifest_path.exists():
            try:
                existing = json.loads(self.manifest_path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise ConfigError(
                    f"{self.manifest_path}: unreadable cache manifest ({exc}); delete the folder to recompute"
                ) from None
            if existing.get("params") != self.params:
                raise ConfigError(
                    f"{self.manifest_path}: parameters differ from the folder's hash; "
                    "delete the folder to recompute"
                )
            return
        write_json_atomic(
            self.manifest_path,
            {"part": self.part, "hash": self.hash, "params": self.params, "created": time.time()},
        )

    def _path(self, key: str) -> Path:
        if not key or "/" in key or key.startswith(".") or key == "manifest":
            raise ValueError(f"bad unit key {key!r}")
        return self.dir / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        p = self._path(key)
        if not p.exists():
            return None
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None  # unreadable: recompute it
        return data.get("result") if isinstance(data, dict) else None

    def put(self, key: str, result: dict[str, Any], elapsed: float) -> None:
        write_json_atomic(self._path(key), {"key": key, "elapsed_s": elapsed, "result": result})

    def elapsed(self, key: str) -> float:
        try:
            return float(json.loads(self._path(key).read_text(encoding="utf-8")).get("elapsed_s", 0.0))
        except (OSError, ValueError):
            return 0.0


def _call(key: str, fn: UnitFn, kwargs: Mapping[str, Any]) -> tuple[str, Any, float]:
    t0 = time.perf_counter()
    result = fn(**kwargs)
    return key, to_json(result), time.perf_counter() - t0


@dataclass
class PartStats:
    """What one :meth:`Runner.run` did: units computed now, units reused from the cache."""

    part: str
    computed: int = 0
    reused: int = 0
    wall_s: float = 0.0
    compute_s: float = 0.0


class Runner(AbstractContextManager["Runner"]):
    """Runs parts of an experiment; use as a context manager (it owns the Dask client)."""

    def __init__(
        self,
        out: Path | str,
        *,
        backend: str = "loky",
        scheduler: str | None = None,
        jobs: int | None = None,
        reporter: Reporter = SILENT,
        connect_timeout: float = 20.0,
    ) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
        if scheduler and backend != "dask":
            raise ConfigError("a scheduler address needs the dask backend")
        if jobs is not None and jobs < 1:
            raise ConfigError("jobs must be at least 1")
        self.out = Path(out)
        self.backend = backend
        self.scheduler = scheduler
        self.jobs = jobs or (os.cpu_count() or 1)
        self.reporter = reporter
        self.connect_timeout = connect_timeout
        self.stats: dict[str, PartStats] = {}
        self._stack = ExitStack()
        self._client: Any = None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> Runner:
        self.out.mkdir(parents=True, exist_ok=True)
        if self.backend == "dask":
            self._connect_dask()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stack.close()

    def _connect_dask(self) -> None:
        try:
            from dask.distributed import Client, LocalCluster  # optional: dask, only for its backend
        except ImportError as e:  # pragma: no cover - dask is a test dependency here
            raise ConfigError(
                "the dask backend needs dask[distributed] (pip install 'dask[distributed]')"
            ) from e
        logging.getLogger("distributed").setLevel(logging.WARNING)  # no INFO chatter on the console
        try:
            if self.scheduler:
                self._client = self._stack.enter_context(
                    Client(self.scheduler, timeout=self.connect_timeout)  # type: ignore[no-untyped-call]
                )
            else:
                cluster = self._stack.enter_context(
                    LocalCluster(  # type: ignore[no-untyped-call]
                        n_workers=self.jobs,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.WARNING,
                    )
                )
                self._client = self._stack.enter_context(Client(cluster))  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError) as e:
            raise ConfigError(f"cannot reach the Dask scheduler {self.scheduler!r}: {e}") from None

    @property
    def description(self) -> str:
        where = f" at {self.scheduler}" if self.scheduler else ""
        return f"{self.backend}{where}, {self.jobs} job(s)"

    @contextmanager
    def _parallel_config(self) -> Iterator[None]:
        import joblib  # heavy: joblib (loky), only when units run

        if self.backend == "loky":  # worker processes die with this one (kill -9 included)
            with joblib.parallel_config(backend="loky", **worker_options()):
                yield
        else:
            with joblib.parallel_config(backend=self.backend):
                yield

    # ------------------------------------------------------------------ work
    def run(
        self,
        part: str,
        params: Mapping[str, Any],
        units: Sequence[Unit],
        *,
        jobs: int | None = None,
        label: str | None = None,
    ) -> dict[str, dict[str, Any]]:
        """Results of every unit (cached or computed now), keyed and ordered like ``units``.

        ``jobs`` overrides the runner's parallelism for this part (timing runs use 1 so that
        measurements do not compete for cores).
        """
        import joblib  # heavy: joblib (loky), only when units run

        keys = [u.key for u in units]
        if len(set(keys)) != len(keys):
            raise ValueError(f"duplicate unit keys in part {part}")
        cache = PartCache(self.out, part, params)
        cache.open()
        results: dict[str, dict[str, Any]] = {}
        todo: list[Unit] = []
        for u in units:
            cached = cache.get(u.key)
            if cached is None:
                todo.append(u)
            else:
                results[u.key] = cached
        st = self.stats.setdefault(part, PartStats(part))
        st.reused += len(units) - len(todo)
        t0 = time.perf_counter()
        if todo:
            n_jobs = min(jobs or self.jobs, len(todo))
            with self.reporter.task(
                label or part, total=len(units), completed=len(units) - len(todo)
            ) as task:
                advance = task.advance
                if n_jobs == 1 and self.backend != "dask":
                    stream: Any = (_call(u.key, u.fn, u.kwargs) for u in todo)
                    for key, result, elapsed in stream:
                        cache.put(key, result, elapsed)
                        results[key] = result
                        st.computed += 1
                        st.compute_s += elapsed
                        advance()
                else:
                    with self._parallel_config():
                        par = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")
                        for key, result, elapsed in par(
                            joblib.delayed(_call)(u.key, u.fn, u.kwargs) for u in todo
                        ):
                            cache.put(key, result, elapsed)
                            results[key] = result
                            st.computed += 1
                            st.compute_s += elapsed
                            advance()
        st.wall_s += time.perf_counter() - t0
        return {k: results[k] for k in keys}

    def part_dir(self, part: str, params: Mapping[str, Any]) -> Path:
        """The cache folder a part with these parameters uses (for files units write)."""
        return PartCache(self.out, part, params).dir

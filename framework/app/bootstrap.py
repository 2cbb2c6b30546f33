"""The default user model, cached in the user data directory.

``hri run activity_scripts/job_interview.yaml`` with no options runs the MPC with LightGBM.
On a fresh machine no model exists yet: :func:`ensure_default_model` then generates the base
dataset (3000 simulated talks of the ``talkative`` persona with a random exploration policy,
the paper's size), trains LightGBM with the paper's hyper-parameters on the grouped 75% split
(the held-out metrics go into the model file), fits the transition model the MPC needs for
horizons above 1, and caches dataset and model. Later runs load the cached file instantly.

Where: ``$HRI_DATA_DIR`` if set, else ``$XDG_DATA_HOME/adaptive-hri``, else
``~/.local/share/adaptive-hri``; models in ``models/``, datasets in ``datasets/``. Delete the
directory to start over.

Concurrent callers (two ``hri run`` at once) are safe: the work happens under an exclusive
file lock (:func:`framework.core.locks.file_lock`), the second caller says that it waits, waits
and then finds the finished model, and every file is written to a temporary name and renamed
into place, so nobody ever reads half a file. A caller that is killed (even with ``kill -9``)
releases the lock, and its dataset workers die with it (:mod:`framework.core.workers`), so the
next run proceeds at once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from framework.core.errors import HriError, ModelFileError
from framework.core.locks import file_lock
from framework.core.paths import data_dir
from framework.core.reporter import SILENT, Reporter
from framework.interaction.features import FEATURE_SCHEMA_VERSION
from framework.learning.dataset import Dataset, read_dataset, write_dataset

DEFAULT_SIMS = 3000
DEFAULT_PERSONA = "talkative"
DEFAULT_MODEL = "lgbm"


def default_dataset_path(
    *, n_sims: int = DEFAULT_SIMS, persona: str = DEFAULT_PERSONA, seed: int = 0
) -> Path:
    return data_dir() / "datasets" / f"base-{persona}-n{n_sims}-s{seed}-schema{FEATURE_SCHEMA_VERSION}.csv"


def default_model_path(
    *, n_sims: int = DEFAULT_SIMS, persona: str = DEFAULT_PERSONA, seed: int = 0, model: str = DEFAULT_MODEL
) -> Path:
    return (
        data_dir() / "models" / f"{model}-{persona}-n{n_sims}-s{seed}-schema{FEATURE_SCHEMA_VERSION}.hrimodel"
    )


def _valid(path: Path) -> bool:
    from framework.learning.user_models import read_header  # heavy: sklearn, lightgbm

    if not path.is_file():
        return False
    try:
        read_header(path)
    except ModelFileError:
        return False
    return True


def ensure_default_model(
    reporter: Reporter = SILENT,
    *,
    n_sims: int = DEFAULT_SIMS,
    persona: str = DEFAULT_PERSONA,
    seed: int = 0,
    model: str = DEFAULT_MODEL,
    params: dict[str, Any] | None = None,
    workers: int | None = None,
) -> Path:
    """Path of the cached default model, generating the dataset and training it if missing.

    ``n_sims``, ``params`` (hyper-parameter overrides) and ``workers`` exist for tests and
    quick runs; the defaults are the paper's.
    """
    path = default_model_path(n_sims=n_sims, persona=persona, seed=seed, model=model)
    if _valid(path) and not params:
        return path
    if params:  # non-default hyper-parameters get their own file
        tag = "-".join(f"{k}{v}" for k, v in sorted(params.items()))
        path = path.with_name(f"{path.stem}-{tag}{path.suffix}")
        if _valid(path):
            return path
    lock = data_dir() / "models" / ".lock"

    def waiting() -> None:
        reporter.message(f"waiting for another hri process that is building the default model (lock {lock})")

    with file_lock(lock, on_wait=waiting):
        if _valid(path):  # someone else finished it while we waited
            return path
        ds_path = default_dataset_path(n_sims=n_sims, persona=persona, seed=seed)
        ds = _ensure_dataset(
            ds_path, n_sims=n_sims, persona=persona, seed=seed, reporter=reporter, workers=workers
        )
        _train_default(ds, ds_path, path, model=model, params=params or {}, seed=seed, reporter=reporter)
    return path


def _ensure_dataset(
    path: Path, *, n_sims: int, persona: str, seed: int, reporter: Reporter, workers: int | None
) -> Dataset:
    if path.is_file():
        try:
            return read_dataset(path)
        except HriError:
            pass  # a damaged cache file: regenerate it
    from simulator.batch.datasets import generate_dataset  # heavy: durable_rules, only on a first run

    reporter.message(
        f"no base dataset cached yet: generating {n_sims} simulated talks ({persona}) into {path}"
    )
    ds = generate_dataset(n_sims, persona=persona, seed=seed, workers=workers, reporter=reporter)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_dataset(ds, path)  # atomic
    return ds


def _train_default(
    ds: Dataset,
    ds_path: Path,
    out: Path,
    *,
    model: str,
    params: dict[str, Any],
    seed: int,
    reporter: Reporter,
) -> None:
    from framework.learning.training import train_model  # heavy: sklearn, lightgbm
    from framework.learning.user_models import save_model  # heavy: sklearn, lightgbm

    result = train_model(ds, model, params, seed=seed, source=str(ds_path), reporter=reporter)
    save_model(result.model, out, result.metadata)  # atomic
    if result.metrics is not None:
        m = result.metrics
        reporter.message(
            f"cached default model {out} (held-out accuracy {m.accuracy:.3f}, macro F1 {m.macro_f1:.3f})"
        )

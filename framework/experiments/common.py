"""What every experiment shares: the protocol (counts), the base dataset, the trained models.

:class:`Protocol` holds every count of SPEC section 9; :data:`PAPER` is the paper's protocol
(the defaults of ``hri experiment``) and :data:`QUICK` the reduced one of
``hri reproduce --quick`` (same code, smaller counts, fewer trees: it is a smoke test of the
pipeline, not a reproduction, and the report says so).

Prerequisites, each cached like any experiment part (see :mod:`framework.experiments.runner`):

* the **base dataset** - ``simulator.batch.datasets.generate_dataset`` with the random
  exploration policy (Algorithm 2), written to ``DIR/data/``;
* the **trained models** - one unit per (model, outlier method): ``framework.learning.training.train_model``
  on the 75% training split (grouped by simulation, stratified, seeded), the held-out metrics,
  the training time, the size of the saved model file, and the held-out predictions (for the
  bootstrap of F1 differences). Files of models trained without outlier removal, and of the
  cleaned variants of ``Protocol.clean_models`` (Fig. 5 evaluates those too), are kept in the
  part's cache folder for the decision experiments; the others are deleted once measured.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict, cast

import numpy as np

from framework.core.errors import ConfigError
from framework.core.events import GAZE_STRATEGIES
from framework.experiments.runner import PartStats, Runner, Unit
from framework.learning.dataset import read_dataset

#: The paper's seven user models, in its tables' order.
MODELS: tuple[str, ...] = ("dt", "rf", "adaboost", "lgbm", "knn", "random", "one_rule")
MODEL_TITLES: dict[str, str] = {
    "dt": "Decision Tree",
    "rf": "Random Forest",
    "adaboost": "AdaBoost",
    "lgbm": "LightGBM",
    "knn": "KNN",
    "random": "Random",
    "one_rule": "One Rule",
}
OUTLIERS: tuple[str, ...] = ("none", "if", "lof", "ocsvm")
OUTLIER_TITLES: dict[str, str] = {
    "none": "none",
    "if": "Isolation Forest",
    "lof": "Local Outlier Factor",
    "ocsvm": "One-class SVM",
}


@dataclass(frozen=True)
class Protocol:
    """Every count of the experiments. Defaults are the paper's protocol (SPEC section 9)."""

    #: simulated experiments in the base dataset (12 samples each)
    sims: int = 3000
    persona: str = "talkative"
    seed: int = 0
    models: tuple[str, ...] = MODELS
    outliers: tuple[str, ...] = OUTLIERS
    #: hyper-parameter overrides per model (empty = the paper's configuration)
    model_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: Fig. 5: simulated experiments (talks of 12 rounds) per model
    experiments: int = 300
    #: Fig. 5 also evaluates these models trained after each outlier removal (the paper evaluates
    #: the cleaned models; the other five models' cleaned variants are only scored in Tables 3-5)
    clean_models: tuple[str, ...] = ("lgbm", "rf")
    rounds: int = 12
    #: Fig. 6: timed decisions per model (3600 = 300 talks x 12 rounds)
    interactions: int = 3600
    #: Fig. 7: talks per simulated individual and repetitions (one individual each)
    talks: int = 50
    repetitions: int = 30
    adapt_models: tuple[str, ...] = ("rf", "lgbm")
    #: bootstrapped base rows per retraining (weight 0.05; the new rows have weight 1). The paper gives
    #: no number; 500 keeps 30 x 50 Random-Forest-500 retrainings within the 90-minute budget here
    #: (2000 rows cost ~5-7 s per retraining, i.e. hours for the whole protocol)
    base_samples: int = 500
    #: beyond the paper: prediction horizons, with this many people (talks) per persona and
    #: setting, on this model, for these personas (shipped ones: greedy is optimal there; the
    #: look-ahead ones: it is not), each with its own base dataset of ``horizon_sims`` talks
    horizons: tuple[int, ...] = (1, 2, 3)
    horizon_experiments: int = 300
    horizon_model: str = "lgbm"
    horizon_personas: tuple[str, ...] = ("talkative", "reserved", "anxious", "lively", "steady", "contrast")
    horizon_sims: int = 1000
    #: RL: training episodes (talks) for the learner, evaluated on `experiments` talks
    rl_episodes: int = 3000
    quick: bool = False

    def __post_init__(self) -> None:
        for name in (
            "sims",
            "experiments",
            "rounds",
            "interactions",
            "talks",
            "repetitions",
            "horizon_experiments",
            "rl_episodes",
        ):
            if int(getattr(self, name)) < 1:
                raise ProtocolError(name, "must be at least 1")
        if self.sims < 8:
            raise ProtocolError(
                "sims", "must be at least 8 (a grouped 25% test split needs several simulations)"
            )
        if self.base_samples < 0:
            raise ProtocolError("base_samples", "must be >= 0")
        bad = [m for m in self.outliers if m not in OUTLIERS]
        if bad:
            raise ProtocolError("outliers", f"has unknown method(s) {bad} (known: {', '.join(OUTLIERS)})")
        if any(h < 1 for h in self.horizons):
            raise ProtocolError("horizons", "must be >= 1")
        if 1 not in self.horizons:
            raise ProtocolError("horizons", "must include 1 (the paper's greedy MPC, the reference)")
        if self.horizon_sims < 8:
            raise ProtocolError("horizon_sims", "must be at least 8")
        if not self.horizon_personas:
            raise ProtocolError("horizon_personas", "must not be empty")

    def params_for(self, model: str) -> dict[str, Any]:
        return dict(self.model_params.get(model, {}))

    def replace(self, **changes: Any) -> Protocol:
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["model_params"] = {k: dict(v) for k, v in self.model_params.items()}
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Protocol:
        """The protocol of :meth:`to_dict` (or its JSON form: lists become tuples again)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"unknown protocol field(s) {', '.join(unknown)}")
        values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        if "model_params" in values:
            values["model_params"] = {k: dict(v) for k, v in d["model_params"].items()}
        return cls(**values)


class ProtocolError(ConfigError):
    """A protocol count or choice out of range; ``option`` names the :class:`Protocol` field."""

    def __init__(self, option: str, problem: str) -> None:
        self.option = option
        self.problem = problem
        super().__init__(f"option '{option}' {problem}")


PAPER = Protocol()

#: ``--quick``: the same pipeline with counts small enough for CI (at most 3 min on 2 cores).
QUICK = Protocol(
    sims=120,
    experiments=12,
    interactions=60,
    talks=6,
    repetitions=3,
    base_samples=300,
    horizon_experiments=6,
    horizon_sims=120,
    rl_episodes=120,
    quick=True,
    model_params={"rf": {"n_estimators": 40}, "adaboost": {"n_estimators": 60}, "lgbm": {"n_estimators": 40}},
)


# --------------------------------------------------------------------------- base dataset


def dataset_path(out: Path, p: Protocol) -> Path:
    return Path(out) / "data" / f"base-{p.persona}-{p.sims}sims-seed{p.seed}.csv"


def base_dataset(runner: Runner, p: Protocol) -> Path:
    """The base dataset file (generated with the random exploration policy if missing)."""
    path = dataset_path(runner.out, p)
    if path.exists():
        return path
    from simulator.batch.datasets import generate_dataset  # heavy: durable_rules

    t0 = time.perf_counter()
    workers = runner.jobs if runner.backend == "loky" else 1
    generate_dataset(
        p.sims, persona=p.persona, seed=p.seed, workers=workers, out=path, reporter=runner.reporter
    )
    runner.stats.setdefault("dataset", _stats("dataset")).wall_s += time.perf_counter() - t0
    return path


def _stats(part: str) -> PartStats:
    return PartStats(part)


# --------------------------------------------------------------------------- trained models


def _encode(labels: np.ndarray) -> str:
    from framework.learning.user_models import encode_labels  # heavy: sklearn, lightgbm

    return encode_digits(encode_labels(labels))


def encode_digits(codes: np.ndarray) -> str:
    """Integer labels 0..9 as a string of digits (compact in JSON); :func:`decode_labels` reverses it."""
    return "".join(str(int(v)) for v in codes)


def decode_labels(s: str) -> np.ndarray:
    return np.frombuffer(s.encode(), dtype=np.uint8).astype(np.int64) - ord("0")


class TrainedModel(TypedDict):
    """What :func:`train_unit` returns (and the cache holds) for one (model, outlier method)."""

    model: str
    outliers: str
    #: :meth:`framework.learning.training.Metrics.to_dict` on the held-out rows
    metrics: dict[str, Any]
    train_seconds: float
    size_bytes: int
    train_rows: int
    removed: int
    #: the predicted label of every held-out row, as digits (:func:`decode_labels`)
    predictions: str
    #: the saved model file, if kept
    path: str | None


def train_unit(
    dataset: str, model: str, outliers: str, seed: int, params: dict[str, Any], model_dir: str, keep: bool
) -> dict[str, Any]:
    """Train one (model, outlier method) on the 75% split; metrics, time, size, predictions."""
    from framework.learning.training import train_model  # heavy: sklearn, lightgbm
    from framework.learning.user_models import save_model  # heavy: sklearn, lightgbm

    ds = read_dataset(dataset)
    res = train_model(ds, model, params, outliers=outliers, seed=seed, source=dataset)
    assert res.metrics is not None
    path = Path(model_dir) / f"{model}-{outliers}.model"
    save_model(res.model, path, metadata=res.metadata)
    size = path.stat().st_size
    pred = res.model.predict(ds.model_inputs()[res.test_index])
    if not keep:
        path.unlink()
    return {
        "model": model,
        "outliers": outliers,
        "metrics": res.metrics.to_dict(),
        "train_seconds": float(res.train_seconds),
        "size_bytes": int(size),
        "train_rows": int(res.metadata["train_rows"]),
        "removed": int(res.metadata["outliers_removed"]),
        "predictions": _encode(pred),
        "path": str(path) if keep else None,
    }


def train_params(p: Protocol, dataset: Path) -> dict[str, Any]:
    params: dict[str, Any] = {
        "dataset": dataset.name,
        "sims": p.sims,
        "persona": p.persona,
        "seed": p.seed,
        "model_params": {k: dict(v) for k, v in sorted(p.model_params.items())},
    }
    if p.clean_models:  # which cleaned model files are kept is part of what the cache holds
        params["kept_cleaned"] = sorted(p.clean_models)
    return params


def trained_models(
    runner: Runner,
    p: Protocol,
    models: tuple[str, ...],
    outliers: tuple[str, ...],
    *,
    label: str = "training user models",
) -> dict[str, TrainedModel]:
    """Results of :func:`train_unit` keyed ``"<model>-<outliers>"`` (cached per unit)."""
    dataset = base_dataset(runner, p)
    params = train_params(p, dataset)
    model_dir = runner.part_dir("models", params)
    model_dir.mkdir(parents=True, exist_ok=True)
    units = [
        Unit(
            f"{m}-{o}",
            train_unit,
            {
                "dataset": str(dataset),
                "model": m,
                "outliers": o,
                "seed": p.seed,
                "params": p.params_for(m),
                "model_dir": str(model_dir),
                "keep": o == "none" or m in p.clean_models,
            },
        )
        for m in models
        for o in outliers
    ]
    # slow models first: better packing of the parallel jobs
    order = {"adaboost": 0, "rf": 1, "lgbm": 2}
    units.sort(key=lambda u: order.get(str(u.kwargs["model"]), 3))
    results = cast(dict[str, TrainedModel], runner.run("models", params, units, label=label))
    for r in results.values():
        path = r.get("path")
        if path and not Path(path).exists():
            raise ConfigError(f"{path}: cached model file is missing; delete {model_dir} to retrain")
    return results


def model_file(runner: Runner, p: Protocol, model: str, outliers: str = "none") -> Path:
    """The saved file of ``model`` trained after outlier removal ``outliers`` (default none;
    cleaned files exist for ``Protocol.clean_models``), training it if needed."""
    if outliers != "none" and model not in p.clean_models:
        raise ConfigError(
            f"the {outliers} variant of {model} is not kept (clean_models: "
            f"{', '.join(p.clean_models) or 'none'})"
        )
    r = trained_models(runner, p, (model,), (outliers,), label=f"training {model}")[f"{model}-{outliers}"]
    return Path(str(r["path"]))


def test_truth(runner: Runner, p: Protocol) -> tuple[np.ndarray, np.ndarray]:
    """True labels (int) and simulation ids of the held-out rows (the same split for every model)."""
    from framework.learning.training import split_dataset  # heavy: sklearn, lightgbm
    from framework.learning.user_models import encode_labels  # heavy: sklearn, lightgbm

    ds = read_dataset(base_dataset(runner, p))
    _, test = split_dataset(ds, seed=p.seed)
    return encode_labels(ds.y[test]), np.asarray(ds.groups[test])


def experiment_seed(seed: int, index: int) -> tuple[int, str]:
    """The simulated person's seed and the robot's gaze strategy of evaluation experiment ``index``.

    Every decision strategy (each user model, each horizon, the RL learner) meets the same
    people in the same order, so comparisons are paired by design.
    """
    rng = np.random.default_rng([seed, 7_919, index])
    return int(rng.integers(0, 2**31 - 1)), GAZE_STRATEGIES[int(rng.integers(0, len(GAZE_STRATEGIES)))]


def chunks(n: int, size: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` covering ``range(n)`` in pieces of at most ``size``."""
    return [(s, min(n, s + size)) for s in range(0, n, size)]

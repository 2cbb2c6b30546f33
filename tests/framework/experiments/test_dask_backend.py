"""An experiment part through a local Dask cluster gives the same results as through loky."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from framework.core.errors import ConfigError
from framework.experiments import rl
from framework.experiments.runner import Runner, Unit

distributed = pytest.importorskip("dask.distributed")


def _units() -> list[Unit]:
    # the RL part's own unit: train a learner on the simulator for a few episodes, evaluate it
    return [
        Unit(
            name,
            rl.rl_unit,
            {
                "learner": name,
                "episodes": 6,
                "experiments": 3,
                "rounds": 4,
                "seed": 5,
                "persona": "talkative",
            },
        )
        for name in rl.LEARNERS
    ]


def test_dask_local_cluster_matches_loky(tmp_path: Path) -> None:
    params = {"test": "dask-vs-loky"}
    with Runner(tmp_path / "loky", backend="loky", jobs=2) as runner:
        loky = runner.run("rl", params, _units())
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        with Runner(tmp_path / "dask", backend="dask", scheduler=cluster.scheduler_address, jobs=2) as runner:
            dask = runner.run("rl", params, _units())
            assert runner.stats["rl"].computed == len(_units())
    assert dask == loky
    assert all(len(r["eval_returns"]) == 3 for r in dask.values())
    # the Dask run wrote the same per-unit cache files
    files = sorted(p.name for p in (tmp_path / "dask" / "cache" / "rl").rglob("*.json"))
    assert files == sorted(p.name for p in (tmp_path / "loky" / "cache" / "rl").rglob("*.json"))
    unit = next((tmp_path / "dask" / "cache" / "rl").rglob("linucb.json"))
    assert json.loads(unit.read_text())["result"] == dask["linucb"]


def test_unreachable_scheduler_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError):
        with Runner(tmp_path, backend="dask", scheduler="tcp://127.0.0.1:9", connect_timeout=2):
            pass

"""The experiments' interface without running one: the registry, saved raw results, the
protocol's JSON form, progress through a reporter, light imports, errors without CLI flags."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from framework.core.errors import ConfigError
from framework.experiments.common import PAPER, QUICK, Protocol, ProtocolError
from framework.experiments.experiment import EXPERIMENTS, NAMES, Experiment, get, load_raw, raw_path, save_raw
from framework.experiments.runner import Runner, Unit, to_json
from tests.support.paths import REPO_ROOT

HEAVY = ("sklearn", "lightgbm", "lleaves", "matplotlib", "scipy", "rich")


def _imported_after(code: str) -> set[str]:
    """The top-level packages imported by running ``code`` in a fresh interpreter."""
    probe = code + "\nimport sys, json\nprint(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))\n"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=REPO_ROOT, check=True
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_experiment_modules_import_nothing_heavy() -> None:
    imports = "\n".join(f"import framework.experiments.{n}" for n in NAMES)
    assert _imported_after(imports + "\nimport framework.experiments.suite") & set(HEAVY) == set()


@pytest.mark.parametrize("argv", [("reproduce", "--help"), ("experiment", "evaluate", "--help")])
def test_experiment_help_imports_nothing_heavy(argv: tuple[str, ...]) -> None:
    code = (
        f"from framework.cli.main import main\ntry:\n    main({list(argv)!r})\nexcept SystemExit:\n    pass\n"
    )
    assert _imported_after(code) & set(HEAVY) == set()


def test_registry_names_every_experiment_once_in_report_order() -> None:
    assert NAMES == ("compare", "evaluate", "timing", "adapt", "horizon", "rl")
    for e in EXPERIMENTS:
        exp = get(e.name)
        assert isinstance(exp, Experiment) and exp.name == e.name and e.heading
    with pytest.raises(ConfigError, match="unknown experiment 'nope'"):
        get("nope")


@pytest.mark.parametrize("protocol", [PAPER, QUICK, QUICK.replace(horizons=(1, 2), seed=3)])
def test_protocol_survives_its_json_form(protocol: Protocol) -> None:
    assert Protocol.from_dict(to_json(protocol.to_dict())) == protocol
    with pytest.raises(ConfigError, match="unknown protocol field"):
        Protocol.from_dict({**protocol.to_dict(), "nonsense": 1})


def test_saved_raw_results_read_back_equal(tmp_path: Path) -> None:
    from framework.experiments.rl import EXPERIMENT, RLRaw

    raw = RLRaw(
        protocol=QUICK,
        learners={"linucb": {"train_returns": [1.5, 2.0], "eval_returns": [0.25], "actions": [0, 3]}},
        mpc={"random": [1.0, -2.5], "lgbm": [3.0, 0.1]},
    )
    saved = save_raw(tmp_path, "rl", raw)
    assert saved == raw and load_raw(tmp_path, EXPERIMENT) == raw
    assert list(load_raw(tmp_path, EXPERIMENT).mpc) == ["random", "lgbm"]  # the order is kept


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no saved raw results of rl"),
        ("{not json", "unreadable raw results"),
        ('{"experiment": "evaluate", "format": 1, "raw": {}}', "not raw results of rl"),
        ('{"experiment": "rl", "format": 1, "raw": {"protocol": {}}}', "incomplete raw results"),
    ],
)
def test_unusable_raw_results_are_one_clear_error(tmp_path: Path, content: str | None, message: str) -> None:
    from framework.experiments.rl import EXPERIMENT

    path = raw_path(tmp_path, "rl")
    if content is not None:
        path.parent.mkdir(parents=True)
        path.write_text(content, encoding="utf-8")
    with pytest.raises(ConfigError, match=message) as err:
        load_raw(tmp_path, EXPERIMENT)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def _double(x: int) -> dict[str, Any]:
    return {"x": 2 * x}


class _Recorder:
    """A :class:`framework.core.reporter.Reporter` that remembers what it was told."""

    def __init__(self) -> None:
        self.tasks: list[tuple[str, int | None, int]] = []
        self.advanced: list[int] = []

    def message(self, text: str) -> None:
        raise AssertionError(f"unexpected message {text!r}")

    @contextmanager
    def task(self, description: str, total: int | None = None, completed: int = 0) -> Iterator[Any]:
        self.tasks.append((description, total, completed))
        yield SimpleNamespace(advance=lambda n=1: self.advanced.append(n))


def test_runner_reports_progress_through_its_reporter(tmp_path: Path) -> None:
    units = [Unit(f"u{i}", _double, {"x": i}) for i in range(3)]
    rec = _Recorder()
    with Runner(tmp_path, backend="threading", jobs=1, reporter=rec) as runner:
        assert runner.run("part", {"p": 1}, units[:1], label="first") == {"u0": {"x": 0}}
        runner.run("part", {"p": 1}, units, label="all")
        runner.run("part", {"p": 1}, units, label="cached")  # nothing to do: no task
    assert rec.tasks == [("first", 1, 0), ("all", 3, 1)]
    assert rec.advanced == [1, 1, 1]
    with Runner(tmp_path, backend="threading", jobs=1) as runner:  # silent by default
        assert runner.run("part", {"p": 2}, units)["u2"] == {"x": 4}


def test_library_errors_name_no_cli_flag(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as err:
        Runner(tmp_path, backend="loky", scheduler="tcp://127.0.0.1:1")
    assert "--" not in str(err.value) and "dask backend" in str(err.value)
    with pytest.raises(ConfigError) as err:
        Runner(tmp_path, jobs=0)
    assert "--" not in str(err.value)
    with pytest.raises(ProtocolError) as perr:
        QUICK.replace(base_samples=-1)
    assert perr.value.option == "base_samples" and str(perr.value) == "option 'base_samples' must be >= 0"

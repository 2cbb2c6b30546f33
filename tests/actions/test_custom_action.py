"""A custom action, loaded exactly as docs/custom_actions.md tells users, used from a script.

The action, the script and the package metadata are taken from the documentation's code
blocks, so the documentation cannot drift from what works: (a) ``--actions my_actions.py``,
(b) an installed distribution with an entry point in the group ``adaptive_hri.actions``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from actions import ACTIONS
from framework.cli.main import main
from framework.core.events import ActionExecuted, ActivityFinished, RobotSpeechStarted
from framework.runtime.event_log import read_log
from tests.support.paths import ACTIVITY_SCRIPTS, REPO_ROOT

DOC = REPO_ROOT / "docs" / "custom_actions.md"


def doc_block(lang: str, index: int = 0) -> str:
    blocks = re.findall(rf"```{lang}\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    return str(blocks[index])


@pytest.fixture()
def study(tmp_path: Path) -> tuple[Path, Path]:
    module = tmp_path / "my_actions.py"
    module.write_text(doc_block("python"), encoding="utf-8")
    script = tmp_path / "wave_study.yaml"
    script.write_text(doc_block("yaml"), encoding="utf-8")
    return module, script


def check_log(log: Path) -> None:
    messages = read_log(log)
    gestures = [
        m.event.params for m in messages if isinstance(m.event, ActionExecuted) and m.event.name == "gesture"
    ]
    assert gestures[0] == {"name": "wave_left", "style": "normal"}
    said = [m.event.text for m in messages if isinstance(m.event, RobotSpeechStarted)]
    assert said[0] == "Hello, nice to meet you!"
    assert [m.event.status for m in messages if isinstance(m.event, ActivityFinished)] == ["completed"]


def test_custom_action_from_a_file(
    study: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    module, script = study
    assert "wave" not in ACTIONS
    # without --actions the script does not validate: the action is unknown
    assert main(["validate", str(script)]) != 0
    out = capsys.readouterr()
    assert f"{script}:4:9: unknown action 'wave'" in out.out + out.err
    log = tmp_path / "wave.jsonl"
    try:
        assert (
            main(
                [
                    "run",
                    str(script),
                    "--actions",
                    str(module),
                    "--decision",
                    "random",
                    "--log",
                    str(log),
                    "-q",
                ]
            )
            == 0
        )
        check_log(log)
        capsys.readouterr()
        assert main(["actions", "--actions", str(module), "--json"]) == 0
        records = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
        assert records["wave"]["description"].startswith("Wave with one arm")
        assert records["wave"]["parameters"]["required"] == ["arm"]
        assert records["wave"]["adaptive"] is False
        # the declared schema is enforced before the robot moves
        bad = tmp_path / "bad_wave.yaml"
        bad.write_text(script.read_text(encoding="utf-8").replace("arm: left", "arm: up"), encoding="utf-8")
        assert main(["run", str(bad), "--actions", str(module), "--decision", "random", "-q"]) == 1
        err = capsys.readouterr().err
        assert f"{bad}:5:" in err and "up" in err
    finally:
        ACTIONS.unregister("wave")


def _install(pkg: Path, site: Path) -> str:
    """Install the package into ``site`` with pip; fall back to writing what pip writes."""
    base = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site)]
    # without build isolation first (fast, offline); setuptools < 70.1 without 'wheel' cannot build
    # a wheel that way, so then with isolation (pip fetches the build backend from the index)
    # (a Python 3.12 venv has no setuptools at all: then only the isolated build can work)
    try:
        import setuptools
    except ImportError:
        offline_build = False
    else:
        version = tuple(int(x) for x in setuptools.__version__.split(".")[:2])
        offline_build = version >= (70, 1) or importlib.util.find_spec("wheel") is not None
    for extra in ([["--no-build-isolation"]] if offline_build else []) + [[]]:
        proc = subprocess.run([*base, *extra, str(pkg)], capture_output=True, text=True, timeout=180)
        if proc.returncode == 0:
            return "pip"
    # no index and no wheel-capable setuptools here: lay out exactly what an install produces
    (site / "my_hri_actions").mkdir(parents=True, exist_ok=True)
    (site / "my_hri_actions" / "__init__.py").write_text(doc_block("python"), encoding="utf-8")
    info = site / "my_hri_actions-0.1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: my-hri-actions\nVersion: 0.1.0\n", encoding="utf-8"
    )
    toml = doc_block("toml")
    group = re.search(r'\[project\.entry-points\."adaptive_hri\.actions"\]\n(.*?)(?:\n\[|\Z)', toml, re.S)
    assert group is not None
    (info / "entry_points.txt").write_text(
        "[adaptive_hri.actions]\n" + group.group(1).replace('"', ""), encoding="utf-8"
    )
    return "dist-info"


def test_custom_action_from_an_installed_package(tmp_path: Path) -> None:
    pkg = tmp_path / "my-hri-actions"
    (pkg / "my_hri_actions").mkdir(parents=True)
    (pkg / "pyproject.toml").write_text(doc_block("toml"), encoding="utf-8")
    (pkg / "my_hri_actions" / "__init__.py").write_text(doc_block("python"), encoding="utf-8")
    site = tmp_path / "site"
    how = _install(pkg, site)
    entry_points = next(site.glob("my_hri_actions-*.dist-info")) / "entry_points.txt"
    assert "[adaptive_hri.actions]" in entry_points.read_text(encoding="utf-8"), how
    print(f"installed by {how}")
    script = tmp_path / "wave_study.yaml"
    script.write_text(doc_block("yaml"), encoding="utf-8")
    log = tmp_path / "installed.jsonl"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(REPO_ROOT)]))

    def hri(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "framework.cli.main", *args],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )

    listed = hri("actions", "--json")
    assert listed.returncode == 0, listed.stderr
    records = {r["name"]: r for r in json.loads(listed.stdout)}
    assert records["wave"]["module"] == "my_hri_actions"
    # no --actions: the action is found through the entry point
    run = hri("run", str(script), "--decision", "random", "--log", str(log), "-q")
    assert run.returncode == 0, run.stderr
    check_log(log)


def test_an_exception_in_a_custom_action_is_one_line_naming_the_step_and_the_action(tmp_path: Path) -> None:
    module = tmp_path / "boom.py"
    module.write_text(
        "from actions import Action, register_action\n\n"
        "@register_action\nclass Boom(Action):\n    name = 'boom'\n\n"
        "    async def execute(self, ctx, params):\n"
        "        raise RuntimeError('the arm is stuck')\n",
        encoding="utf-8",
    )
    script = tmp_path / "s.yaml"
    script.write_text('version: "1"\nname: s\nsteps:\n  - say: hi\n  - do: boom\n', encoding="utf-8")

    def run(*extra: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [
                sys.executable,
                "-m",
                "framework.cli.main",
                *extra,
                "run",
                str(script),
                "--actions",
                str(module),
                "--decision",
                "random",
                "-q",
            ],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=REPO_ROOT,
            check=False,
        )

    plain = run()
    assert plain.returncode == 1
    assert plain.stderr.splitlines() == [
        f"error: talk 1 failed: {script}:5:5: do step failed: "
        "action 'boom' raised RuntimeError: the arm is stuck"
    ]
    for flag in ("-v", "--debug"):  # the traceback, on request
        assert "raise RuntimeError('the arm is stuck')" in run(flag).stderr, flag


@pytest.mark.parametrize("imports", ["actions", "framework.interaction.action"])
def test_a_duplicate_action_name_from_an_actions_file_names_the_file(tmp_path: Path, imports: str) -> None:
    module = tmp_path / "dup.py"
    module.write_text(
        f"from {imports} import Action, register_action\n\n"
        "@register_action\nclass Say(Action):\n    name = 'say'\n\n"
        "    async def execute(self, ctx, params):\n        return None\n",
        encoding="utf-8",
    )
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "framework.cli.main",
            "validate",
            "--actions",
            str(module),
            str(ACTIVITY_SCRIPTS / "quiz.yaml"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO_ROOT,
        check=False,
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr
    [line] = out.stderr.splitlines()
    assert "action 'say'" in line and "already registered" in line and str(module) in line, line

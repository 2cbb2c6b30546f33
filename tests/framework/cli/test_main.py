"""The ``hri`` command line itself: start-up cost, interrupts, help texts, output to files."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.paths import ACTIVITY_SCRIPTS, REPO_ROOT

SCRIPTS = ACTIVITY_SCRIPTS
#: Modules that the commands that do not need them must not import (each costs 0.1-1 s).
HEAVY = (
    "sklearn",
    "lightgbm",
    "lleaves",
    "matplotlib",
    "scipy",
    "durable",
    "aiomqtt",
    "cv2",
    "pandas",
    "rich",
)


def _imported_by(*argv: str) -> set[str]:
    """The top-level packages imported by ``hri ARGV...`` (in a fresh interpreter)."""
    code = (
        "import json, sys\n"
        "from framework.cli.main import main\n"
        "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        "sys.stdout.flush()\n"
        "print('\\n' + json.dumps(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *argv],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO_ROOT,
        check=False,
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize(
    "argv",
    [
        ("--help",),
        ("run", "--help"),
        ("validate", str(SCRIPTS / "job_interview.yaml"), str(SCRIPTS / "museum_guide.yaml")),
    ],
    ids=["help", "run-help", "validate"],
)
def test_help_and_validate_import_no_heavy_module(argv: tuple[str, ...]) -> None:
    assert _imported_by(*argv) & set(HEAVY) == set()


def _hri(
    *argv: str, env: dict[str, str] | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "framework.cli.main", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO_ROOT,
        env=env,
        check=False,
    )


def test_output_to_a_pipe_is_plain_and_unwrapped() -> None:
    out = _hri("run", str(SCRIPTS / "job_interview.yaml"), "--decision", "random")
    assert out.returncode == 0, out.stderr
    assert "\x1b[" not in out.stdout  # no colours or control codes
    lines = out.stdout.splitlines()
    long = [line for line in lines if "says “" in line and len(line) > 80]
    assert long, "expected utterances longer than 80 columns"
    assert all(line.rstrip().endswith(")") for line in long)  # each utterance and its duration on one line
    summary = next(i for i, line in enumerate(lines) if line.startswith("session summary"))
    assert "bad:" in lines[summary + 3] and "good:" in lines[summary + 3] and "neutral:" in lines[summary + 3]
    assert lines[summary + 4].startswith("1 talk(s), 13 rounds")  # the table row was not wrapped


def test_make_console_on_a_non_terminal_never_wraps(capsys: pytest.CaptureFixture[str]) -> None:
    from framework.cli.console import make_console

    text = "word " * 60 + "/a/very/long/path/" * 8
    make_console().print(text)
    make_console(stderr=True).print(text)
    make_console().rule("heading")
    out, err = capsys.readouterr()
    assert out.splitlines()[0] == text.rstrip() and err.strip() == text.strip()
    assert len(out.splitlines()[1]) == 80


def _interrupt_when(proc: subprocess.Popen[str], line_start: str) -> tuple[str, str]:
    """Wait (generously) for a stderr line starting with ``line_start``, then press Ctrl-C: SIGINT to
    the process group, as a terminal does."""
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if line.startswith(line_start):
            break
    else:
        raise AssertionError(f"never printed {line_start!r}: {''.join(seen)}")
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return out, "".join(seen) + err


def test_ctrl_c_while_the_parser_is_built_prints_one_line() -> None:
    # the import of a sub-command module blocks until Ctrl-C: the interrupt lands in start-up
    code = (
        "import sys, time\n"
        "import framework.cli.main as m\n"
        "real = m.importlib.import_module\n"
        "def slow(name, *a):\n"
        "    if name == 'framework.cli.run_cmd':\n"
        "        print('importing', file=sys.stderr, flush=True)\n"
        "        time.sleep(120)\n"
        "    return real(name, *a)\n"
        "m.importlib.import_module = slow\n"
        "sys.exit(m.main(['validate', 'x.yaml']))\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    out, err = _interrupt_when(proc, "importing")
    assert (proc.returncode, err) == (130, "importing\ninterrupted\n")


def test_ctrl_c_while_the_first_model_is_built_prints_no_traceback(tmp_path: Path) -> None:
    env = dict(os.environ, HRI_DATA_DIR=str(tmp_path / "data"))  # no model yet: start-up builds one
    argv = [sys.executable, "-m", "framework.cli.main", "run", str(SCRIPTS / "job_interview.yaml")]
    proc = subprocess.Popen(
        argv,
        cwd=REPO_ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    out, err = _interrupt_when(proc, "no base dataset cached yet")
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.splitlines()[-1].startswith("interrupted")


def _parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    out = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                out += _parsers(sub)
    return out


def test_help_texts_are_plain_text() -> None:
    from framework.cli.main import build_parser

    parsers = _parsers(build_parser())
    assert len(parsers) > 15
    for p in parsers:
        text = p.format_help()
        for markup in ("``", ":mod:", ":class:", ":func:", ":data:", ":meth:", "%%"):
            assert markup not in text, (p.prog, markup)


def test_readme_says_how_to_get_hri_on_the_path_before_using_it_bare() -> None:
    import re

    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    lines = [line.strip() for block in blocks for line in block.splitlines()]
    activate = lines.index(
        "source .venv/bin/activate        # puts hri (and this python) on the PATH; 'deactivate' undoes it"
    )
    bare = [i for i, line in enumerate(lines) if line.startswith("hri ")]
    assert bare and min(bare) > activate  # every bare 'hri' comes after the activation


@pytest.mark.parametrize(
    ("argv", "line"),
    [
        (
            ["run", "x.yaml", "--horizon", "abc"],
            "error: argument --horizon: invalid int value: 'abc' (see hri run --help)",
        ),
        (["run"], "error: the following arguments are required: SCRIPT (see hri run --help)"),
        (["--nope"], "error: unrecognized arguments: --nope (see hri --help)"),
        (["train", "--data"], "error: argument --data: expected one argument (see hri train --help)"),
        (
            ["serve", "decision", "--broker"],
            "error: argument --broker: expected one argument (see hri serve decision --help)",
        ),
        (
            ["experiment", "horizon", "--out", "o", "--seed", "x"],
            "error: argument --seed: invalid int value: 'x' (see hri experiment horizon --help)",
        ),
    ],
    ids=["run-type", "run-missing", "top-unknown", "train", "serve-decision", "experiment"],
)
def test_usage_errors_are_one_line(argv: list[str], line: str, capsys: pytest.CaptureFixture[str]) -> None:
    from framework.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(argv)
    out, err = capsys.readouterr()
    assert exc.value.code == 2
    assert out == "" and err == line + "\n"


def test_every_command_parser_gives_one_line_errors() -> None:
    from framework.cli.main import _Parser, build_parser

    parsers = _parsers(build_parser())
    assert len(parsers) > 15
    assert all(type(p) is _Parser for p in parsers), [p.prog for p in parsers if type(p) is not _Parser]

"""Scripts and actions that never end (issue 11): an action that never returns fails its step
after its timeout (``Action.timeout``, a ``do`` step's ``timeout:``), a handler that triggers
itself ends the talk with one line. Each probe runs ``hri run`` in a subprocess with a timeout,
so a regression (a hang) fails the test instead of blocking the suite."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.paths import REPO_ROOT

HANG = """import asyncio
from actions import Action, register_action


@register_action
class Hang(Action):
    name = "hang"

    async def execute(self, ctx, params):
        await asyncio.Event().wait()  # never returns


@register_action
class HangBriefly(Action):
    name = "hang_briefly"
    timeout = 2.5

    async def execute(self, ctx, params):
        await asyncio.Event().wait()
"""


def run(script: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "framework.cli.main",
            "run",
            str(script),
            "--decision",
            "random",
            "-q",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO_ROOT,
        check=False,
    )


@pytest.mark.parametrize(
    "step,limit",
    [
        ("  - do: hang\n", "60 s"),  # the documented default (Action.timeout)
        ("  - do: hang_briefly\n", "2.5 s"),  # the action's own timeout
        ("  - do: hang\n    timeout: 0.5\n", "0.5 s"),  # the step's
    ],
)
def test_an_action_that_never_returns_fails_its_step(tmp_path: Path, step: str, limit: str) -> None:
    module = tmp_path / "hang.py"
    module.write_text(HANG)
    script = tmp_path / "s.yaml"
    script.write_text('version: "1"\nname: s\nsteps:\n  - say: hi\n' + step)
    proc = run(script, "--actions", str(module))  # hung for ever before
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.splitlines() == [
        f"error: talk 1 failed: {script}:5:5: do step: action "
        f"'{step.split()[2]}' did not finish within {limit} of clock time "
        "(its timeout; a do step may set another with 'timeout:')"
    ]


def test_a_bad_step_timeout_is_a_validation_error(tmp_path: Path) -> None:
    script = tmp_path / "s.yaml"
    script.write_text('version: "1"\nname: s\nsteps:\n  - do: say\n    params: {text: hi}\n    timeout: -1\n')
    proc = run(script)
    assert proc.returncode == 1 and f"{script}:6:14: 'timeout' must be > 0" in proc.stderr, proc.stderr


SELF = """version: "1"
name: s
handlers:
  - name: echo
    on: log_message
    mode: parallel
    steps:
      - log: "again"
steps:
  - log: "start"
  - ask: "How are you?"
"""

PING_PONG = """version: "1"
name: s
handlers:
  - name: ping
    on: log_message
    mode: parallel
    when: event.message == "pong"
    steps:
      - log: "ping"
  - name: pong
    on: log_message
    mode: parallel
    when: event.message == "ping"
    steps:
      - log: "pong"
steps:
  - log: "ping"
  - ask: "How are you?"
"""


@pytest.mark.parametrize("text,handler", [(SELF, "echo"), (PING_PONG, "p")])
def test_a_handler_that_triggers_itself_ends_the_talk_with_one_line(
    tmp_path: Path, text: str, handler: str
) -> None:
    script = tmp_path / "s.yaml"
    script.write_text(text)
    proc = run(script)  # hung for ever (at 0 s of virtual time) before
    assert proc.returncode == 1, proc.stderr
    (line,) = proc.stderr.splitlines()
    assert line.startswith(f"error: talk 1 failed: {script}:") and f"handler '{handler}" in line, line
    assert "triggers itself" in line, line

"""Processes and signals (issue 11): worker processes die with their parent, a lock held by a
dead process never blocks the next run, SIGTERM stops like Ctrl-C. Every probe runs ``hri`` in
its own session (process group) with deadlines, and the group is killed at the end whatever
happened, so a regression fails the test without leaving processes behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.paths import HRI, INTERVIEW, REPO_ROOT

SCRIPT = str(INTERVIEW)


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, ppid) of a live process, None when it is gone (a zombie counts as gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    state, ppid = text[text.rindex(")") + 2 :].split()[:2]
    return None if state in ("Z", "X") else (state, int(ppid))


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid``."""
    parents: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            st = _stat(int(entry))
            if st is not None:
                parents[int(entry)] = st[1]
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier and c not in out}
        out |= frontier
    return out


def wait_until(cond: object, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def start(*argv: str, env: dict[str, str], hri: list[str] = HRI) -> subprocess.Popen[str]:
    """``hri ARGV`` in its own session (``python -m framework.cli.main`` unless ``hri`` says)."""
    return subprocess.Popen(
        [*hri, *argv],
        cwd=REPO_ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[str]]]:
    """Processes a test starts; their process groups (and every descendant) are killed at the end."""
    started: list[subprocess.Popen[str]] = []
    watched: set[int] = set()
    yield started
    for p in started:
        watched |= descendants(p.pid)
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except OSError:
            pass
        p.kill()
        p.communicate(timeout=30)
    for pid in watched:
        if _stat(pid) is not None:
            os.kill(pid, signal.SIGKILL)


def _env(tmp_path: Path) -> dict[str, str]:
    return {
        **os.environ,
        "HRI_DATA_DIR": str(tmp_path / "data"),
        "HRI_BACKGROUND_COMPILE": "0",
        "PYTHONUNBUFFERED": "1",
    }


def _workers_of(proc: subprocess.Popen[str], n: int, timeout: float = 120) -> set[int]:
    wait_until(
        lambda: len(descendants(proc.pid)) >= n or proc.poll() is not None, timeout, f"{n} worker processes"
    )
    assert proc.poll() is None, proc.communicate()
    return descendants(proc.pid)


def _all_gone(pids: set[int], timeout: float = 30) -> None:
    wait_until(
        lambda: all(_stat(p) is None for p in pids),
        timeout,
        f"the workers {sorted(p for p in pids if _stat(p) is not None)} to die with their parent",
    )


GENERATE = ("generate", "--sims", "1500", "--workers", "2", "--seed", "3", "--no-progress")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_generate_workers_die_with_it_and_the_resume_proceeds(
    tmp_path: Path, procs: list[subprocess.Popen[str]], sig: int
) -> None:
    out = tmp_path / "d.csv"
    env = _env(tmp_path)
    first = start(*GENERATE, "--out", str(out), env=env)
    procs.append(first)
    parts = out.with_name(out.name + ".parts")
    wait_until(
        lambda: len(list(parts.glob("chunk_*.csv"))) >= 2 or first.poll() is not None,
        180,
        "two finished chunks",
    )
    workers = _workers_of(first, 2)
    os.kill(first.pid, sig)
    first.wait(timeout=60)
    if sig == signal.SIGTERM:
        assert first.returncode == 143, first.communicate()
        assert "Traceback" not in first.communicate()[1]
    _all_gone(workers)  # before: orphans went on computing and held the output lock
    second = start(*GENERATE, "--out", str(out), env=env)
    procs.append(second)
    _, err = second.communicate(timeout=600)
    assert second.returncode == 0, err  # before: "another 'hri generate' is writing ..."
    assert out.is_file() and not parts.exists()


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_first_run_killed_while_building_the_model_does_not_block_the_next(
    tmp_path: Path, procs: list[subprocess.Popen[str]], sig: int
) -> None:
    env = _env(tmp_path)
    run = ("run", SCRIPT, "--talks", "1", "-q")
    first = start(*run, env=env)
    procs.append(first)
    workers = _workers_of(first, 2, timeout=180)  # generating the default model's dataset
    os.kill(first.pid, sig)
    first.wait(timeout=60)
    if sig == signal.SIGTERM:
        _, err = first.communicate()
        assert first.returncode in (130, 143) and "Traceback" not in err, err
        assert err.strip().splitlines()[-1].startswith("interrupted"), err
    _all_gone(workers)  # before: they held models/.lock and the next run blocked until killed
    second = start(*run, env=env)
    procs.append(second)
    workers = _workers_of(second, 2, timeout=180)  # it got the lock: it builds the model itself
    assert second.poll() is None


def test_reproduce_sigterm_leaves_no_process(tmp_path: Path, procs: list[subprocess.Popen[str]]) -> None:
    env = _env(tmp_path)
    proc = start(
        "reproduce",
        "--quick",
        "--only",
        "compare",
        "--jobs",
        "2",
        "--no-progress",
        "--out",
        str(tmp_path / "out"),
        env=env,
    )
    procs.append(proc)
    workers = _workers_of(proc, 2, timeout=240)  # loky workers (and loky's resource tracker)
    workers |= descendants(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143 and "Traceback" not in err, err
    _all_gone(workers, timeout=60)  # before: 3 processes were left


def test_die_with_parent_in_a_plain_pool(tmp_path: Path) -> None:
    """The initializer itself: a pool's workers end when the process that made them is killed."""
    code = (
        "import os, sys, time\n"
        "from framework.core.workers import process_pool\n"
        "pool = process_pool(2)\n"
        "pids = {pool.submit(os.getpid).result() for _ in range(8)}\n"
        "fs = [pool.submit(time.sleep, 600) for _ in range(2)]\n"
        "print(' '.join(map(str, sorted(pids))), flush=True)\n"
        "time.sleep(600)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], cwd=REPO_ROOT, stdout=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        assert proc.stdout is not None
        pids = {int(p) for p in proc.stdout.readline().split()}
        assert pids and all(_stat(p) is not None for p in pids)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        _all_gone(pids)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except OSError:
            pass
        proc.wait(timeout=30)


#: The console script of this environment (``[project.scripts]``), as a user runs it.
HRI_SCRIPT = Path(sys.executable).with_name("hri")

#: A ``sitecustomize`` that stops the start-up at the import of one module (``$PAUSE_AT``) and
#: says so (creates ``$PAUSED``): the signal then lands at that moment whatever the machine's speed.
PAUSE_AT_IMPORT = """\
import os, sys, time
class _PauseAt:
    def find_spec(self, name, path=None, target=None):
        if name == os.environ["PAUSE_AT"]:
            sys.meta_path.remove(self)
            open(os.environ["PAUSED"], "w").close()
            time.sleep(120)
        return None
sys.meta_path.insert(0, _PauseAt())
"""


@pytest.mark.parametrize(
    ("module", "sig"),
    [
        ("framework.cli.main", signal.SIGINT),  # the first thing the console script imports
        ("framework.core.errors", signal.SIGINT),  # in the middle of framework.cli.main's imports
        ("logging", signal.SIGTERM),
        ("framework.cli.run_cmd", signal.SIGINT),  # main() builds the parser: its own handlers
    ],
)
def test_a_stop_signal_during_start_up_prints_one_line(
    tmp_path: Path, procs: list[subprocess.Popen[str]], module: str, sig: int
) -> None:
    """Ctrl-C in the first instants of ``hri``: before, a KeyboardInterrupt traceback from the
    imports of framework.cli.main (and exit by SIGINT); now ``interrupted`` and 130 (143)."""
    assert "framework.cli.entry" in HRI_SCRIPT.read_text(), (
        f"{HRI_SCRIPT} is stale: reinstall the package (pip install -e .)"
    )
    (tmp_path / "sitecustomize.py").write_text(PAUSE_AT_IMPORT)
    paused = tmp_path / "paused"
    env = {
        **_env(tmp_path),
        "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path), os.environ.get("PYTHONPATH")])),
        "PAUSE_AT": module,
        "PAUSED": str(paused),
    }
    proc = start("run", SCRIPT, "-q", env=env, hri=[str(HRI_SCRIPT)])
    procs.append(proc)
    wait_until(lambda: paused.exists() or proc.poll() is not None, 120, f"the import of {module}")
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    assert proc.returncode == 128 + sig, (proc.returncode, err)
    assert err.strip().splitlines() == ["interrupted"], err


def _complete_lines(path: Path) -> list[str]:
    """The lines of a file that end with a newline (a line being written is not one yet)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return []
    return text.splitlines()[: text.count("\n")]


def test_a_real_time_run_killed_with_sigkill_leaves_its_log_up_to_the_kill(
    tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    """``kill -9`` of a real-time run: every line of the log is complete JSON, and the log holds
    the events up to about a second before the kill, not only those up to the last round
    boundary (the writer flushes at least every FLUSH_S wall seconds while events arrive)."""
    from framework.core.events import Message
    from framework.runtime.event_log import FLUSH_AFTER

    log = tmp_path / "run.jsonl"
    proc = start(
        "run", SCRIPT, "--realtime", "--speed", "10", "--decision", "random", "--log", str(log), "-q",
        env=_env(tmp_path),
    )  # fmt: skip
    procs.append(proc)

    def logged() -> list[Message]:
        return [Message.from_json(line) for line in _complete_lines(log)]

    def boundary(messages: list[Message]) -> bool:
        return any(type(m.event).__name__ in FLUSH_AFTER for m in messages)

    # The first round lasts 44 s of the script (4.4 s here): until it ends only the timed flush
    # can bring events to the file.
    wait_until(
        lambda: (m := logged()) and (m[-1].time >= 5.0 or boundary(m)) or proc.poll() is not None,
        300,
        "events in the log",
    )
    assert proc.poll() is None, proc.communicate()
    before = logged()
    assert not boundary(before), "nothing reached the log before the first round ended"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    text = log.read_text(encoding="utf-8")
    assert text.endswith("\n"), text[-300:]  # no half-written line
    after = [Message.from_json(line) for line in text.splitlines()]  # every line parses
    assert len(after) >= len(before) and after[-1].time >= 5.0

"""Stop signals handled in one place (framework.core.signals): the asyncio helper and the
recording one for a main thread that only waits (``hri robot serve``)."""

from __future__ import annotations

import asyncio
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

from framework.core import signals
from framework.core.signals import STOP_SIGNALS, on_stop_signal, record_stop_signals

DEADLINE_S = 30.0


def _wait_for(condition: Callable[[], object]) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)  # the handler runs in the main thread between bytecodes


@pytest.mark.parametrize("sig", STOP_SIGNALS)
def test_record_stop_signals_records_and_restores(sig: signal.Signals) -> None:
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    stopped: list[int] = []
    restore = record_stop_signals(stopped)
    try:
        os.kill(os.getpid(), sig)
        _wait_for(lambda: stopped)
        assert stopped == [int(sig)]
        os.kill(os.getpid(), sig)  # every signal is recorded, nothing else happens
        _wait_for(lambda: len(stopped) == 2)
        assert stopped == [int(sig), int(sig)]
    finally:
        restore()
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before


def test_record_stop_signals_off_the_main_thread_installs_nothing() -> None:
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    result: list[object] = []

    def install() -> None:
        try:
            restore = record_stop_signals([])
            restore()
            result.append("ok")
        except Exception as exc:  # noqa: BLE001 - reported below
            result.append(exc)

    t = threading.Thread(target=install)
    t.start()
    t.join(DEADLINE_S)
    assert result == ["ok"]
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before


@pytest.mark.parametrize("once", [True, False])
def test_on_stop_signal_calls_back_once_or_every_time(once: bool) -> None:
    calls: list[int] = []

    async def main() -> list[signal.Signals]:
        loop = asyncio.get_running_loop()
        with on_stop_signal(loop, calls.append, once=once) as installed:
            os.kill(os.getpid(), signal.SIGTERM)
            while not calls:
                await asyncio.sleep(0.01)
            if not once:
                os.kill(os.getpid(), signal.SIGTERM)
                while len(calls) < 2:
                    await asyncio.sleep(0.01)
            return installed

    assert asyncio.run(asyncio.wait_for(main(), DEADLINE_S)) == list(STOP_SIGNALS)
    assert calls == [int(signal.SIGTERM)] * (1 if once else 2)


def test_a_stop_signal_inside_a_fork_hook_is_delivered_again() -> None:
    """Python ignores an exception raised in an ``os.register_at_fork`` callback (logging's run
    in the parent after every fork, a worker pool starting): Ctrl-C landing there was lost and
    the run went on. The handler sends the signal again instead, to be raised outside the hook."""
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers are installed in the main thread only")
    code = compile(
        "import sys\ndef _releaseLock():\n    return sys._getframe()\n",
        os.path.join("lib", "logging", "__init__.py"),
        "exec",
    )
    namespace: dict[str, Any] = {}
    exec(code, namespace)
    hook_frame = namespace["_releaseLock"]()
    with signals.stop_signals_raise(), pytest.raises(signals.Interrupted) as info:
        try:
            signals._raise(signal.SIGINT, hook_frame)
        except signals.Interrupted:
            pytest.fail("raised inside a fork hook, where Python would ignore it")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the signal comes again and is raised here
            time.sleep(0.01)
    assert info.value.exit_code == 130

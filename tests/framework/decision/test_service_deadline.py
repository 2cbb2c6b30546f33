"""The decision service under a model that freezes (issue 11): every decision is bounded by the
service's deadline, the other clients go on being served, one client's module is never called
twice at once, and SIGTERM stops the service at once. The slow module is registered here."""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, ClassVar

import pytest

from framework.core.bus import EventBus
from framework.core.clock import WallClock
from framework.decision.module import Decision, DecisionContext, DecisionModule, register_decision_module
from framework.decision.remote import RemoteDecision
from framework.decision.service import DecisionService, ServiceLimits
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation
from tests.support.mosquitto import Broker
from tests.support.paths import REPO_ROOT

pytestmark = pytest.mark.timeout(180)
CTX = DecisionContext(RoundObservation(), ExpressiveState())


@register_decision_module
class FreezingDecision(DecisionModule):
    """The instance that gets the first decide call (the first client's) blocks in ``decide`` -
    synchronously, as a model stuck in C code would - until the test releases it; every other
    instance answers at once."""

    name = "test-freezing"
    instances: ClassVar[list[FreezingDecision]] = []
    frozen_one: ClassVar[FreezingDecision | None] = None
    release = threading.Event()

    def __init__(self, seed: int = 0) -> None:
        self.frozen = False
        self.calls = 0
        self.running = 0
        self.overlapped = False
        FreezingDecision.instances.append(self)

    async def decide(self, context: DecisionContext) -> Decision:
        if FreezingDecision.frozen_one is None:
            FreezingDecision.frozen_one, self.frozen = self, True
        self.calls += 1
        self.running += 1
        self.overlapped |= self.running > 1
        try:
            if self.frozen:
                FreezingDecision.release.wait(60)  # blocks the thread it runs in (never the loop)
            return Decision(action="louder", reason=f"call {self.calls}")
        finally:
            self.running -= 1


def test_a_frozen_model_is_bounded_and_never_freezes_other_clients() -> None:
    FreezingDecision.instances.clear()
    FreezingDecision.frozen_one = None
    FreezingDecision.release.clear()

    async def main() -> None:
        bus = EventBus(WallClock())
        svc = DecisionService(bus, module="test-freezing", limits=ServiceLimits(decision_deadline_s=0.5))
        await svc.start()
        await bus.start()
        a = RemoteDecision(bus, client_id="robot-a", deadline_s=20.0, fallback="fixed")
        b = RemoteDecision(bus, client_id="robot-b", deadline_s=20.0, fallback="fixed")
        await a.setup()
        await b.setup()
        t0 = time.monotonic()
        first = asyncio.ensure_future(a.decide(CTX))  # robot-a's module freezes
        while FreezingDecision.frozen_one is None:
            await asyncio.sleep(0.01)
        served = await b.decide(CTX)  # robot-b is served meanwhile (before: it waited for robot-a)
        assert served.reason.startswith("remote"), served.reason
        late = await first
        assert late.reason.startswith("fallback"), late.reason  # an error within the deadline
        assert "deadline of 0.5 s" in late.reason and time.monotonic() - t0 < 15, late.reason
        again = await a.decide(CTX)  # still frozen: refused, the module is not called twice at once
        assert again.reason.startswith("fallback") and "still running" in again.reason, again.reason
        FreezingDecision.release.set()
        frozen = FreezingDecision.frozen_one
        assert frozen is not None
        while frozen.running:
            await asyncio.sleep(0.01)
        assert (await a.decide(CTX)).reason.startswith("remote")  # recovered
        assert frozen.calls == 2 and not frozen.overlapped
        await a.shutdown()
        await b.shutdown()
        await svc.stop()
        await bus.stop()
        assert svc.stats.timeouts == 1 and svc.stats.decided == 2

    WallClock().run(main())


SERVE = """import sys, threading
from framework.decision.module import Decision, DecisionModule, register_decision_module

@register_decision_module
class Stuck(DecisionModule):
    name = "test-stuck"

    async def decide(self, context):
        threading.Event().wait()  # a model that never returns (e.g. a corrupt tree loops in C)
        return Decision(action="louder")

from framework.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.mqtt
def test_the_service_answers_and_stops_on_sigterm_while_a_model_is_stuck(
    broker: Broker, tmp_path: Path
) -> None:
    stats = tmp_path / "stats.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            SERVE,
            "serve",
            "decision",
            "--broker",
            broker.url,
            "--module",
            "test-stuck",
            "--decision-deadline",
            "0.5",
            "--stats",
            str(stats),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "decision service ready" in line, line
        from framework.mqtt.transport import MqttTransport

        reasons: list[str] = []

        async def main() -> None:
            bus = EventBus(WallClock(), MqttTransport(broker.url))
            await bus.start()
            rd = RemoteDecision(bus, deadline_s=10.0, fallback="fixed")
            await rd.setup()
            for _ in range(2):
                reasons.append((await rd.decide(CTX)).reason)
            await rd.shutdown()
            await bus.stop()

        WallClock().run(main())
        assert "deadline of 0.5 s" in reasons[0] and "still running" in reasons[1], reasons
        proc.send_signal(signal.SIGTERM)  # before: ignored, the loop was frozen in decide
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0 and "Traceback" not in err, err
    summary: dict[str, Any] = json.loads(stats.read_text())
    assert summary["timeouts"] == 1 and summary["errors"] == 2, summary


def test_a_worker_cancelled_as_its_decision_arrives_is_cancelled() -> None:
    """The flake behind 'hri serve decision did not exit within 60 s of SIGTERM' after a flood:
    ``asyncio.wait_for`` (Python 3.11) returned the decision and swallowed the cancellation
    when it came just after the decision was settled; the worker went on serving and stop()
    waited for it for ever. Whenever the cancellation lands, the wait is cancelled now."""

    async def main() -> None:
        bus = EventBus(WallClock())
        svc = DecisionService(bus, module="random")
        await svc.start()
        await bus.start()
        loop = asyncio.get_running_loop()
        c = svc._client("c", "r", loop.time())
        assert c is not None
        outcomes = set()
        for hops in range(8):  # the cancellation 0..7 callbacks after the decision's
            task = loop.create_task(svc._decide(c, CTX))
            await asyncio.sleep(0)  # its thread is started
            for t in threading.enumerate():
                if t.name == "decide:c":
                    t.join(30)  # blocking the loop: the decision is settled on it next
            cancelled: list[bool] = []

            def cancel_after(
                n: int, task: asyncio.Task[Decision] = task, cancelled: list[bool] = cancelled
            ) -> None:
                if n:
                    loop.call_soon(cancel_after, n - 1)
                else:
                    cancelled.append(task.cancel())  # False: the task had already returned

            loop.call_soon(cancel_after, hops)
            await asyncio.wait([task])
            while not cancelled:
                await asyncio.sleep(0)
            assert task.cancelled() == cancelled[0], f"cancelled {hops} callbacks after the decision"
            outcomes.add(task.cancelled())
        assert outcomes == {True, False}  # both sides of the race were tried
        await svc.stop()
        await bus.stop()

    WallClock().run(main())

"""The MQTT transport, the decision service and the remote decision module against a real Mosquitto.

Every test here starts its own ``mosquitto`` on a free loopback port (see ``tests/support/mosquitto.py``).
"""

from __future__ import annotations

import asyncio
import io
import json
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import aiomqtt
import pytest
from rich.console import Console

from framework.core.bus import EventBus
from framework.core.clock import VirtualClock, WallClock
from framework.core.errors import ConfigError
from framework.core.events import (
    DecisionReply,
    DecisionRequest,
    FacePosition,
    GazeSample,
    Message,
    OverflowEvent,
    RobotStateChanged,
)
from framework.decision.module import (
    DECISION_MODULES,
    Decision,
    DecisionContext,
    DecisionModule,
    Feedback,
    register_decision_module,
)
from framework.decision.remote import RemoteDecision
from framework.decision.service import DecisionService, encode_feedback
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation
from framework.mqtt.transport import MqttTransport
from tests.support.mosquitto import Broker, free_port
from tests.support.paths import HRI, INTERVIEW, REPO_ROOT
from tests.support.waiting import wait_until, wall

pytestmark = [pytest.mark.mqtt, pytest.mark.timeout(120)]

CTX = DecisionContext(RoundObservation(), ExpressiveState())


# --------------------------------------------------------------------------- counting module
@register_decision_module
class CountingDecision(DecisionModule):
    """Test module: numbers its own decisions and feedback (one instance per client)."""

    name = "test-counting"
    instances: list[CountingDecision] = []

    def __init__(self, seed: int = 0) -> None:
        self.decisions = 0
        self.feedbacks = 0
        self.talks: list[int] = []
        CountingDecision.instances.append(self)

    async def decide(self, context: DecisionContext) -> Decision:
        self.decisions += 1
        return Decision(action="louder", reason=f"call {self.decisions}")

    async def feedback(self, feedback: Feedback) -> None:
        self.feedbacks += 1

    async def end_talk(self, talk: int) -> None:
        self.talks.append(talk)


# --------------------------------------------------------------------------- transport
def test_same_envelopes_topics_and_qos_over_the_broker(broker: Broker) -> None:
    async def main() -> None:
        a = EventBus(WallClock(), MqttTransport(broker.url, client_id="robot-a"))
        b = EventBus(WallClock(), MqttTransport(broker.url, client_id="robot-b"))
        other = EventBus(WallClock(), MqttTransport(broker.url, prefix="lab2"))
        raw: list[aiomqtt.Message] = []
        await a.start()
        await b.start()
        await other.start()
        assert a.origin == "robot-a" and b.origin == "robot-b"  # the default origin became unique
        got_b = b.subscribe("#")
        got_other = other.subscribe("#")
        own = a.subscribe("perception/#")
        async with aiomqtt.Client("127.0.0.1", broker.port) as spy:
            await spy.subscribe("hri/#", qos=1)
            await asyncio.sleep(0.2)
            sent = [
                await a.publish(GazeSample(source="camera", direction="left")),
                await a.publish(FacePosition(source="camera", face_id=3, x=0.25, y=0.75, width=0.1)),
                await a.publish(RobotStateChanged(robot="pepper", state={"volume": "high"}, cause="louder")),
                await a.publish(DecisionRequest(request_id="r1", client="robot-a", context={"x": 1})),
            ]
            received = [await asyncio.wait_for(got_b.get(), 5) for _ in sent]
            async with asyncio.timeout(5):
                async for m in spy.messages:
                    raw.append(m)
                    if len(raw) == len(sent):
                        break
        assert [(m.topic, m.event, m.seq, m.origin) for m in received] == [
            (m.topic, m.event, m.seq, m.origin) for m in sent
        ]
        assert [m.time for m in received] == pytest.approx([m.time for m in sent], abs=1e-5)
        # On the wire: prefixed topics, the JSON envelope with its schema version, QoS per topic.
        assert [str(m.topic) for m in raw] == [f"hri/{m.topic}" for m in sent]
        for m, s in zip(raw, sent, strict=True):
            payload = json.loads(m.payload)
            assert payload["v"] == 1 and payload["type"] == type(s.event).__name__
            assert Message.from_dict(payload).event == s.event
        assert [m.qos for m in raw] == [0, 0, 1, 1]
        # Our own messages are not delivered back to us (only the local copy), other prefixes see nothing.
        await asyncio.sleep(0.2)
        assert len(own) == 2
        assert len(got_other) == 0
        await wait_until(lambda: a.transport.stats()["published"] == 4)  # type: ignore[attr-defined]
        for bus in (a, b, other):
            await bus.stop()

    wall(main())


def test_unreachable_broker_is_a_one_line_error_not_a_hang() -> None:
    port = free_port()

    async def main() -> None:
        bus = EventBus(WallClock(), MqttTransport(f"mqtt://127.0.0.1:{port}", connect_timeout=2.0))
        t0 = time.monotonic()
        with pytest.raises(ConfigError) as err:
            await bus.start()
        assert time.monotonic() - t0 < 60.0  # bounded by the connect timeout, not a hang
        msg = str(err.value)
        assert f"cannot connect to MQTT broker mqtt://127.0.0.1:{port}" in msg
        assert "connection refused" in msg and "\n" not in msg

    wall(main())


def test_virtual_clock_is_refused(broker: Broker) -> None:
    async def main() -> None:
        bus = EventBus(VirtualClock(), MqttTransport(broker.url))
        with pytest.raises(ConfigError, match="needs a wall clock"):
            await bus.start()

    VirtualClock().run(main())


def test_wrong_credentials_are_refused_clearly(tmp_path: Path) -> None:
    b = Broker(tmp_path / "secure", users={"robot": "s3cret"})
    b.start()
    try:

        async def main() -> None:
            ok = EventBus(WallClock(), MqttTransport(b.url_with("robot", "s3cret")))
            await ok.start()
            await ok.stop()
            for url, why in (
                (b.url_with("robot", "Xyzzy-42"), "user name or password"),
                (b.url_with("intruder", "s3cret"), "user name or password"),
                (b.url, "not authorised"),
            ):
                bus = EventBus(WallClock(), MqttTransport(url))
                with pytest.raises(ConfigError) as err:
                    await bus.start()
                msg = str(err.value)
                assert why in msg and "\n" not in msg, msg
                assert "Xyzzy" not in msg  # the password is masked

        wall(main())
        # The command line prints one line and exits 2, no traceback.
        r = subprocess.run(
            [*HRI, "serve", "decision", "--broker", b.url_with("robot", "Xyzzy-42"), "--module", "random"],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=REPO_ROOT,
        )
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "refused the connection" in lines[0], r.stderr
        assert "user name or password" in lines[0]
        assert "Traceback" not in r.stderr and "Xyzzy" not in r.stderr
    finally:
        b.stop()


def test_reconnect_resubscribe_and_outage_buffer(broker: Broker) -> None:
    """Events published while the broker is down are buffered and sent after the restart, in order."""

    async def main() -> None:
        # The receiver retries fast, the sender slowly: the receiver is subscribed again first.
        rx = EventBus(WallClock(), MqttTransport(broker.url, backoff_initial=0.02, backoff_max=0.1))
        tx = EventBus(WallClock(), MqttTransport(broker.url, backoff_initial=1.5, backoff_max=1.5))
        await rx.start()
        await tx.start()
        sub = rx.subscribe("robot/#")
        await asyncio.sleep(0.2)
        await tx.publish(RobotStateChanged(cause="before"))
        assert (await asyncio.wait_for(sub.get(), 5)).event.cause == "before"  # type: ignore[attr-defined]
        await wait_until(lambda: tx.transport.stats()["published"] == 1)  # type: ignore[attr-defined]  # acked
        broker.kill()
        await wait_until(lambda: not tx.transport.connected and not rx.transport.connected)  # type: ignore
        for i in range(20):
            await tx.publish(RobotStateChanged(cause=f"outage-{i}"))
        assert tx.transport.stats()["buffered"] == 20  # type: ignore[attr-defined]
        broker.start()
        causes = [(await asyncio.wait_for(sub.get(), 10)).event.cause for _ in range(20)]  # type: ignore
        assert causes == [f"outage-{i}" for i in range(20)]
        for bus in (tx, rx):
            st = bus.transport.stats()  # type: ignore[attr-defined]
            assert st["reconnects"] >= 1 and st["connected"] and st["dropped"] == 0, st
        await tx.stop()
        await rx.stop()

    wall(main())


def test_outage_buffer_bound_drops_are_counted_and_reported(broker: Broker) -> None:
    async def main() -> None:
        tx = EventBus(WallClock(), MqttTransport(broker.url, outage_buffer=50, backoff_initial=0.05))
        rx = EventBus(WallClock(), MqttTransport(broker.url, backoff_initial=0.02, backoff_max=0.05))
        await tx.start()
        overflow = tx.subscribe("system/overflow")
        await rx.start()
        got = rx.subscribe("#")
        broker.kill()
        await wait_until(lambda: not tx.transport.connected)  # type: ignore[attr-defined]
        await tx.publish(DecisionRequest(request_id="keep-me", client="c"))  # QoS 1
        for i in range(200):
            tx.publish_nowait(GazeSample(direction="left", source=f"s{i}"))  # QoS 0
        st = tx.transport.stats()  # type: ignore[attr-defined]
        assert st["dropped"] == 151 and st["buffered"] == 50
        reports = []
        while (m := overflow.get_nowait()) is not None:
            reports.append(m.event)
        assert [r.dropped for r in reports if isinstance(r, OverflowEvent)] == [1, 10, 100]
        assert all(r.subscriber.startswith("mqtt-outbox:") for r in reports)  # type: ignore[attr-defined]
        broker.start()
        await wait_until(lambda: rx.transport.connected and tx.transport.stats()["buffered"] == 0)  # type: ignore
        await asyncio.sleep(0.5)
        kinds = [m.event for m in (got.get_nowait() for _ in range(len(got))) if m is not None]
        # The QoS 1 request survived (QoS 0 perception is dropped first); the newest samples were kept.
        assert any(isinstance(e, DecisionRequest) and e.request_id == "keep-me" for e in kinds)
        gaze = [e.source for e in kinds if isinstance(e, GazeSample)]
        assert gaze and gaze[-1] == "s199" and "s0" not in gaze
        await tx.stop()
        await rx.stop()

    wall(main())


# --------------------------------------------------------------------------- decision service
def test_retried_requests_are_answered_once_and_never_applied_twice() -> None:
    """In-process (virtual time): same ids -> one application, identical replies from the cache."""

    async def main() -> None:
        bus = EventBus(clock)
        CountingDecision.instances.clear()
        svc = DecisionService(bus, module="test-counting")
        await svc.start()
        await bus.start()
        replies = bus.subscribe("decision/reply/#")
        fb = Feedback(context=CTX, action="louder", after=RoundObservation(), reward=0.5, label="good")
        requests = [
            DecisionRequest(request_id="d1", client="A", context=CTX.to_dict()),
            DecisionRequest(request_id="f1", client="A", context=encode_feedback(fb), kind="feedback"),
            DecisionRequest(request_id="e1", client="A", context={"talk": 0}, kind="end_talk"),
        ]
        for r in requests:
            for _ in range(3):  # the original and two retries
                await bus.publish(r)
                await clock.sleep(0.01)
        await clock.sleep(0.1)
        got = [m.event for m in (replies.get_nowait() for _ in range(len(replies))) if m is not None]
        assert all(isinstance(e, DecisionReply) and e.error is None for e in got)
        ids = [e.request_id for e in got]  # type: ignore[attr-defined]
        assert ids == ["d1"] * 3 + ["f1"] * 3 + ["e1"] * 3
        assert got[0] == got[1] == got[2]  # the retry got the very same decision
        module = next(i for i in CountingDecision.instances if i.decisions)
        assert (module.decisions, module.feedbacks, module.talks) == (1, 1, [0])
        s = svc.summary()
        assert (s["decided"], s["feedback"], s["end_talks"], s["duplicates"]) == (1, 1, 1, 6)
        await svc.stop()
        await bus.stop()

    clock = VirtualClock()
    clock.run(main())


def test_several_robots_share_one_service_each_with_its_own_state(broker: Broker) -> None:
    async def main() -> None:
        CountingDecision.instances.clear()
        sbus = EventBus(WallClock(), MqttTransport(broker.url))
        svc = DecisionService(sbus, module="test-counting")
        await svc.start()
        await sbus.start()
        robots = []
        for name in ("pepper-1", "pepper-2"):
            bus = EventBus(WallClock(), MqttTransport(broker.url))
            rd = RemoteDecision(bus, client_id=name, deadline_s=5.0)
            await bus.start()
            await rd.setup()
            robots.append((bus, rd))
        await asyncio.sleep(0.2)
        (bus1, r1), (bus2, r2) = robots
        reasons1 = [(await r1.decide(CTX)).reason for _ in range(3)]
        reasons2 = [(await r2.decide(CTX)).reason for _ in range(2)]
        await r1.feedback(Feedback(context=CTX, action="louder", after=RoundObservation(), reward=1.0))
        await r2.end_talk(0)
        assert reasons1 == [
            "remote test-counting: call 1",
            "remote test-counting: call 2",
            "remote test-counting: call 3",
        ]
        assert reasons2 == ["remote test-counting: call 1", "remote test-counting: call 2"]
        s = svc.summary()
        assert s["clients"] == ["pepper-1", "pepper-2"]
        assert s["per_client"]["pepper-1"]["decided"] == 3 and s["per_client"]["pepper-1"]["feedback"] == 1
        assert s["per_client"]["pepper-2"]["decided"] == 2 and s["per_client"]["pepper-2"]["end_talks"] == 1
        assert r1.stats["answered"] == 3 and r1.stats["fallbacks"] == 0
        for bus, rd in robots:
            await rd.shutdown()
            await bus.stop()
        await svc.stop()
        await sbus.stop()

    wall(main())


def test_remote_decision_falls_back_without_a_service() -> None:
    async def main() -> None:
        bus = EventBus(clock)
        rd = RemoteDecision(bus, deadline_s=1.0, retry_s=0.25, fallback="random", seed=3)
        await bus.start()
        await rd.setup()
        t0 = clock.now()
        d = await rd.decide(CTX)
        assert clock.now() - t0 == pytest.approx(1.0)
        assert d.action in CTX.candidates
        assert d.reason.startswith(
            "fallback to local random policy: the decision service did not answer within 1 s (4 attempts)"
        )
        assert rd.stats["retries"] == 3 and rd.stats["fallbacks"] == 1

    clock = VirtualClock()
    clock.run(main())
    with pytest.raises(ConfigError, match="fallback 'nope'"):
        RemoteDecision(EventBus(), fallback="nope")
    with pytest.raises(ConfigError, match="needs a bus"):
        RemoteDecision(None)
    assert "remote" in DECISION_MODULES


# --------------------------------------------------------------------------- two processes
def _start_service(broker: Broker, *extra: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [*HRI, "serve", "decision", "--broker", broker.url, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert "decision service ready" in line, line + (
        proc.stderr.read() if proc.stderr and proc.poll() is not None else ""
    )
    return proc


def _stop_service(proc: subprocess.Popen[str]) -> dict[str, Any]:
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def _decisions(log: Path) -> list[dict[str, Any]]:
    events = [json.loads(line) for line in log.read_text().splitlines() if line.startswith("{")]
    return [e["data"] for e in events if e["type"] == "DecisionMade"]


def wait_for_decisions(
    log: Path, n: int, *, run: subprocess.Popen[str] | None = None, timeout: float = 240.0
) -> None:
    """Wait until the run's event log (flushed at every round boundary) holds ``n`` decisions.

    Progress, not the clock, is what is waited for: the deadline is only a last resort on a
    machine that may be very busy, and a run that ends early fails at once with its output."""
    end = time.monotonic() + timeout
    while True:
        try:
            seen = log.read_text(encoding="utf-8").count('"type":"DecisionMade"')
        except FileNotFoundError:
            seen = 0
        if seen >= n:
            return
        if run is not None and run.poll() is not None:
            out, err = run.communicate()
            raise AssertionError(f"the run ended after {seen} decisions: {out}{err}")
        assert time.monotonic() < end, f"only {seen} decisions in {log} after {timeout} s"
        time.sleep(0.02)


def test_interview_across_two_processes_survives_a_broker_restart(
    broker: Broker, tmp_path: Path, small_model: Path
) -> None:
    """``hri serve decision`` (MPC over a real LightGBM model) and ``hri run --decision remote`` in two
    processes; the broker is killed and restarted mid-interview; no decision is lost or duplicated."""
    service = _start_service(broker, "--model", str(small_model))
    log = tmp_path / "run.jsonl"
    run = subprocess.Popen(
        [
            *HRI,
            "run",
            str(INTERVIEW),
            "--broker",
            broker.url,
            "--decision",
            "remote",
            "--speed",
            "150",
            "--log",
            str(log),
            "-q",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    try:
        wait_for_decisions(log, 4, run=run)
        broker.kill()
        broker.start()
        out, err = run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
    stats = _stop_service(service)
    assert run.returncode == 0, err
    assert "12 decisions" in out
    decisions = _decisions(log)
    assert sorted(d["round"] for d in decisions) == list(range(1, 13))  # none lost, none twice
    assert all(d["module"] == "remote" for d in decisions)
    assert all(d["reason"].startswith("remote mpc: MPC H=1 (lgbm") for d in decisions), [
        d["reason"] for d in decisions
    ]
    assert all(len(d["scores"]) == 14 for d in decisions)  # the service's predictions came along
    # The service applied each decision, feedback and end of talk exactly once (retries came from the cache).
    assert (stats["decided"], stats["feedback"], stats["end_talks"]) == (12, 12, 1), stats
    assert len(stats["clients"]) == 1
    assert stats["transport"]["reconnects"] >= 1


def test_fallback_when_the_service_stops_mid_interview(broker: Broker, tmp_path: Path) -> None:
    """The service is stopped (SIGTERM, clean) after 3 decisions: the interview goes on locally and
    the transcript says so for every later decision."""
    from framework.app.session import Session, SessionConfig

    service = _start_service(broker, "--module", "random")
    stats: dict[str, Any] = {}
    text = io.StringIO()
    log = tmp_path / "fallback.jsonl"

    def stopper() -> None:
        wait_for_decisions(log, 3)
        stats.update(_stop_service(service))

    killer = threading.Thread(target=stopper, daemon=True)
    killer.start()
    cfg = SessionConfig(
        script=INTERVIEW,
        seed=1,
        speed=40,
        decision="remote",
        broker=broker.url,
        log=log,
        decision_options={"deadline_s": 1.0, "retry_s": 0.2, "fallback": "fixed"},
        console=Console(file=text, width=200, force_terminal=False),
    )
    try:
        result = Session(cfg).run()
    finally:
        killer.join(60)
    assert result.ok and len(result.talks[0].decisions) == 12
    assert stats["decided"] >= 3
    reasons = [d["reason"] for d in _decisions(log)]
    assert len(reasons) == 12
    remote = [r for r in reasons if r.startswith("remote")]
    fallback = [
        r
        for r in reasons
        if r.startswith("fallback to local fixed policy: the decision service did not answer within 1 s")
    ]
    # however long stopping the service takes on a busy machine, every decision after it falls back
    assert len(remote) >= 3 and len(fallback) >= 1 and len(remote) + len(fallback) == 12
    assert reasons.index(fallback[0]) > reasons.index(remote[-1])  # once gone, it stays gone
    transcript = text.getvalue()
    assert "fallback to local fixed policy" in transcript
    assert "using the local fixed policy" in transcript  # the one warning line


def test_serve_decision_command_errors() -> None:
    r = subprocess.run(
        [*HRI, "serve", "decision", "--broker", "mqtt://host:abc", "--module", "random"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO_ROOT,
    )
    assert (
        r.returncode == 2 and "malformed broker URL" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    )
    r = subprocess.run(
        [*HRI, "serve", "decision", "--broker", "mqtt://127.0.0.1:1"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO_ROOT,
    )
    assert r.returncode == 2 and "needs --model" in r.stderr


def test_serve_decision_checks_the_modules_options_at_start_naming_its_flags(small_model: Path) -> None:
    for extra, message in (
        (["--horizon", "0"], "error: decision module 'mpc': --horizon must be at least 1 (got 0)"),
        (
            ["--option", "horizon=0"],
            "error: decision module 'mpc': option 'horizon' must be at least 1 (got 0)",
        ),
    ):
        r = subprocess.run(
            [
                *HRI,
                "serve",
                "decision",
                "--broker",
                "mqtt://127.0.0.1:1",
                "--model",
                str(small_model),
                *extra,
            ],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=REPO_ROOT,
        )
        assert (r.returncode, r.stderr.strip()) == (2, message)  # before connecting to the broker


def test_tls_broker_with_a_lab_ca(tmp_path: Path) -> None:
    """mqtts:// against a TLS listener with a self-signed lab certificate."""
    import shutil

    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.skip("openssl is not installed")
    cert, key = tmp_path / "lab.pem", tmp_path / "lab.key"
    subprocess.run(
        [
            openssl,
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            str(key),
            "-out",
            str(cert),
            "-days",
            "2",
            "-subj",
            "/CN=localhost",
            "-addext",
            "subjectAltName=IP:127.0.0.1,DNS:localhost",
        ],
        check=True,
        capture_output=True,
    )
    b = Broker(tmp_path / "tls", extra_config=f"certfile {cert}\nkeyfile {key}")
    b.start()
    try:

        async def main() -> None:
            ok = EventBus(WallClock(), MqttTransport(f"mqtts://127.0.0.1:{b.port}?ca={cert}"))
            await ok.start()
            plain = EventBus(WallClock(), MqttTransport(f"mqtts://127.0.0.1:{b.port}", ca_file=cert))
            await plain.start()
            sub = plain.subscribe("robot/#")
            await asyncio.sleep(0.2)
            await ok.publish(RobotStateChanged(cause="over tls"))
            assert (await asyncio.wait_for(sub.get(), 5)).event.cause == "over tls"  # type: ignore[attr-defined]
            await ok.stop()
            await plain.stop()
            # The system CA store does not know the lab certificate: a clear one-line refusal.
            bad = EventBus(WallClock(), MqttTransport(f"mqtts://127.0.0.1:{b.port}", connect_timeout=3))
            with pytest.raises(ConfigError) as err:
                await bad.start()
            assert "TLS handshake failed" in str(err.value) and "\n" not in str(err.value)
            # A plain client on the TLS port gets no MQTT answer: a timeout, not a hang.
            t0 = time.monotonic()
            with pytest.raises(ConfigError):
                await EventBus(WallClock(), MqttTransport(b.url, connect_timeout=1.0)).start()
            assert time.monotonic() - t0 < 60  # bounded by the connect timeout, not a hang

        wall(main())
    finally:
        b.stop()

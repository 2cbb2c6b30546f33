"""Hostile input and faults against the decision service and the MQTT transport (issue 11).

Every probe runs on loopback against a real Mosquitto (``tests/support/mosquitto.py``), bounded in count
and time; each test reproduces one finding of the issue and failed before its fix.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import aiomqtt
import pytest

from framework.core.bus import EventBus
from framework.core.clock import VirtualClock, WallClock
from framework.core.errors import ConfigError
from framework.core.events import (
    DecisionReply,
    DecisionRequest,
    EmotionSample,
    EventError,
    FacePosition,
    GazeSample,
    JsonLimits,
    LogMessage,
    Message,
    SilenceDetected,
)
from framework.core.topics import segment_problem, unique_id
from framework.decision.module import DecisionContext
from framework.decision.remote import RemoteDecision
from framework.decision.service import DecisionService, ServiceLimits
from framework.interaction.expressive_state import ExpressiveState
from framework.interaction.observation import RoundObservation
from framework.mqtt.transport import MqttTransport
from tests.support.mosquitto import Broker
from tests.support.paths import FLOOD_SCRIPT, HRI, INTERVIEW, REPO_ROOT
from tests.support.waiting import wait_until, wall

pytestmark = [pytest.mark.mqtt, pytest.mark.timeout(180)]

CTX = DecisionContext(RoundObservation(), ExpressiveState())


def envelope(ev: Any, topic: str | None = None, origin: str = "attacker") -> str:
    return Message(topic or ev.topic, ev, 0.0, 1, origin=origin).to_json()


def start_service(broker: Broker, *extra: str, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [*HRI, "serve", "decision", "--broker", broker.url, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
        env=env,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "decision service ready" not in line:
        proc.kill()
        raise AssertionError(line + (proc.stderr.read() if proc.stderr else ""))
    return proc


def stop_service(proc: subprocess.Popen[str], sig: int = signal.SIGTERM) -> tuple[dict[str, Any], str]:
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "internal error" not in err, err
    return json.loads(out.strip().splitlines()[-1]), err


# --------------------------------------------------------------------------- 1, 7: schema, signals
def _garbage(prefix: str = "hri") -> list[tuple[str, bytes]]:
    """The issue's probes and more: (MQTT topic, payload)."""
    ctx = CTX.to_dict()

    def req(topic_client: str, **fields: Any) -> tuple[str, bytes]:
        data = {"request_id": "x1", "client": topic_client, "context": ctx, "kind": "decide", "run": "r"}
        data.update(fields)
        env = {
            "v": 1,
            "type": "DecisionRequest",
            "topic": f"decision/request/{topic_client}",
            "t": 0,
            "seq": 1,
            "origin": "attacker",
            "data": data,
        }
        return f"{prefix}/decision/request/{topic_client}", json.dumps(env).encode()

    deep = "[" * 50_000 + "]" * 50_000
    return [
        req("evil", client="a\x01b"),  # a control character: an invalid reply topic
        req("evil", client=42),  # numeric client: broke the shutdown
        req("evil", request_id=["a", "list"]),  # a list id: a traceback per message
        req("evil", request_id=""),
        req("evil", request_id="i" * 10_000),
        req("evil", kind=["decide"]),
        req("evil", kind="explode"),
        req("evil", protocol=1),
        req("evil", protocol=True),
        req("evil", context=[1, 2]),
        req("evil", context={"observation": {}, "robot_state": {}, "round": 10**30}),
        req("evil", context={"talk": 1e308 * 10}),
        req("evil", kind="end_talk", context={"talk": "soon"}),
        req("evil", client="other"),  # a client id that is not the topic's
        req("evil", client="a+b"),
        req("evil", context={"candidates": ["explode"], "observation": {}, "robot_state": {}}),
        (
            f"{prefix}/decision/request/evil",
            b'{"v": 1, "type": "DecisionRequest", "data": {"client": "evil", '
            b'"request_id": "d", "context": ' + deep.encode() + b"}}",
        ),
        (f"{prefix}/decision/request/evil", b"{" * 100_000),
        (f"{prefix}/decision/request/evil", b"\xff\xfe not utf-8"),
        (f"{prefix}/decision/request/evil", b"[1, 2, 3]"),
        (
            f"{prefix}/decision/request/evil",
            b'{"v": 1, "type": "DecisionRequest", "data": {"x": 1' + b"9" * 5000 + b"}}",
        ),
        (f"{prefix}/decision/request/evil", b"x" * 600_000),  # over the payload limit
        (
            f"{prefix}/decision/request/evil",
            json.dumps(
                {
                    "v": 1,
                    "type": "GazeSample",
                    "topic": "decision/request/evil",
                    "data": {"direction": "left"},
                }
            ).encode(),
        ),
        (f"{prefix}/decision/request", envelope(DecisionRequest(request_id="old", client="evil")).encode()),
    ]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_garbage_never_stops_the_service_and_signals_always_stop_it(
    broker: Broker, tmp_path: Path, sig: int
) -> None:
    """Probes interleaved with a robot's requests: every valid request is answered, the
    connection is never dropped, and SIGTERM / SIGINT stop the service with its --stats file."""
    stats_file = tmp_path / "stats.json"
    service = start_service(broker, "--module", "random", "--stats", str(stats_file))
    answered = 0
    try:

        async def main() -> None:
            nonlocal answered
            bus = EventBus(WallClock(), MqttTransport(broker.url))
            await bus.start()
            rd = RemoteDecision(bus, deadline_s=5.0, fallback="fixed")
            await rd.setup()
            async with aiomqtt.Client("127.0.0.1", broker.port) as attacker:
                for _round in range(3):
                    for topic, payload in _garbage():
                        await attacker.publish(topic, payload, qos=1)
                    for _ in range(3):
                        d = await rd.decide(CTX)
                        assert not d.reason.startswith("fallback"), d.reason
                        answered += 1
                # A stream of deeply nested JSON with valid requests between: all answered.
                deep = b"[" * 200_000
                for _ in range(30):
                    await attacker.publish("hri/decision/request/evil", deep, qos=0)
                for _ in range(5):
                    d = await rd.decide(CTX)
                    assert not d.reason.startswith("fallback"), d.reason
                    answered += 1
            await rd.shutdown()
            await bus.stop()

        wall(main())
    finally:
        stats, err = stop_service(service, sig)
    assert answered == 14
    assert stats["decided"] == 14 and len(stats["clients"]) == 1, stats
    # Refused by the service's schema, or before: by the transport (an envelope whose event is for
    # another topic - a client id that is not the topic's - or that is no envelope at all).
    t = stats["transport"]
    assert stats["refused"] >= 3 * 10 and t["rejected"] >= 3 * 4, (stats, t)
    # Every probe is counted once (protocol 1's 'decision/request' is not even subscribed to).
    assert stats["refused"] + t["rejected"] + t["decode_errors"] == 3 * 23 + 30, (stats, t)
    assert stats["transport"]["connects"] == 1 and stats["transport"]["reconnects"] == 0
    assert json.loads(stats_file.read_text()) == stats
    assert err.count("\n") < 80, err  # one line per refusal, the first ten and then powers of two


def test_request_schema_refuses_with_one_line(caplog: pytest.LogCaptureFixture) -> None:
    """In-process: the probes' requests are refused before use; the summary still sorts."""

    async def main() -> None:
        bus = EventBus(clock)
        svc = DecisionService(bus, module="random")
        await svc.start()
        await bus.start()
        replies = bus.subscribe("decision/reply/#")
        bad: list[tuple[str, dict[str, Any]]] = [
            ("decision/request/a", {"client": 42}),
            ("decision/request/a", {"client": "a", "request_id": ["x"]}),
            ("decision/request/a", {"client": "a\x01b"}),
            ("decision/request/a", {"client": "a", "kind": "nope"}),
            ("decision/request/a", {"client": "a", "context": {"talk": float("nan")}, "kind": "end_talk"}),
            ("decision/request/b", {"client": "a"}),
        ]
        for topic, fields in bad:
            data = {"request_id": "r", "client": "a", "context": CTX.to_dict(), "run": "x", **fields}
            ev = DecisionRequest(**data)
            bus.deliver(Message(topic, ev, 0.0, 1, origin="attacker"))
        await clock.sleep(0.1)
        s = svc.summary()
        assert s["refused"] == len(bad) and s["clients"] == [] and s["decided"] == 0
        got = [m.event for m in (replies.get_nowait() for _ in range(len(replies))) if m is not None]
        # Only requests with a valid client and id on their own topic are answered (with an error).
        assert [(e.client, bool(e.error)) for e in got if isinstance(e, DecisionReply)] == [("a", True)] * 2
        await svc.stop()
        await bus.stop()

    clock = VirtualClock()
    with caplog.at_level(logging.WARNING, logger="adaptive_hri.decision_service"):
        clock.run(main())
    lines = [r.getMessage() for r in caplog.records if r.name == "adaptive_hri.decision_service"]
    assert len(lines) == 6 and all("\n" not in line for line in lines), lines
    assert not any(r.exc_info for r in caplog.records)


def _feedback_ctx() -> dict[str, Any]:
    return {
        "context": CTX.to_dict(),
        "action": "louder",
        "after": RoundObservation().to_dict(),
        "reward": 0.5,
    }


def _with(d: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    d = json.loads(json.dumps(d))
    *outer, last = path.split(".")
    inner = d
    for key in outer:
        inner = inner[key]
    if value is _DROP:
        del inner[last]
    else:
        inner[last] = value
    return d


_DROP = object()


@pytest.mark.parametrize(
    "kind,context,expected",
    [
        (
            "decide",
            _with(CTX.to_dict(), "observation", "str"),
            "decide: 'observation' must be an object, not str",
        ),
        ("decide", _with(CTX.to_dict(), "observation", _DROP), "decide: 'observation' is missing"),
        (
            "decide",
            _with(CTX.to_dict(), "robot_state.volume", "ultra"),
            "'robot_state.volume' must be one of low,",
        ),
        ("decide", _with(CTX.to_dict(), "robot_state.gaze", 3), "'robot_state.gaze' must be true or false"),
        (
            "decide",
            _with(CTX.to_dict(), "observation.gaze.contact", -5),
            "'observation.gaze.contact' must be a share",
        ),
        (
            "decide",
            _with(CTX.to_dict(), "observation.gaze.INJECTED", 0.5),
            "'observation.gaze' has an unknown key",
        ),
        (
            "decide",
            _with(CTX.to_dict(), "observation.emotions.happy", 1.5),
            "'observation.emotions.happy' must be",
        ),
        ("decide", _with(CTX.to_dict(), "observation.user_speech_time", "x"), "must be a number in [0, 1]"),
        (
            "decide",
            _with(CTX.to_dict(), "observation.silence_detected", -1),
            "must be a non-negative integer",
        ),
        (
            "decide",
            _with(CTX.to_dict(), "observation.triggered.face_lost", 0.5),
            "must be a non-negative integer",
        ),
        ("decide", _with(CTX.to_dict(), "talk", -1), "decide: 'talk' must be a non-negative integer"),
        ("decide", _with(CTX.to_dict(), "mood", 1), "decide: 'context' has an unknown field 'mood'"),
        ("feedback", {}, "feedback: 'action' is missing"),
        ("feedback", _with(_feedback_ctx(), "context", _DROP), "feedback: 'context' is missing"),
        (
            "feedback",
            _with(_feedback_ctx(), "context.observation", _DROP),
            "'context.observation' is missing",
        ),
        ("feedback", _with(_feedback_ctx(), "context.robot_state.pitch", "x"), "'context.robot_state.pitch'"),
        ("feedback", _with(_feedback_ctx(), "after.gaze.contact", 7), "'after.gaze.contact' must be a share"),
        ("feedback", _with(_feedback_ctx(), "action", "dance"), "'action' must be an adaptive action name"),
        ("feedback", _with(_feedback_ctx(), "reward", "high"), "'reward' must be a finite number"),
        ("feedback", _with(_feedback_ctx(), "label", "great"), "'label' must be one of bad, neutral, good"),
    ],
)
def test_request_context_is_schema_checked(kind: str, context: dict[str, Any], expected: str) -> None:
    """Before: AttributeError / KeyError as the reply, or a decision on an impossible state."""

    async def main() -> list[DecisionReply]:
        bus = EventBus(clock)
        svc = DecisionService(bus, module="random")
        await svc.start()
        await bus.start()
        replies = bus.subscribe("decision/reply/#")
        ev = DecisionRequest(request_id="r", client="a", context=context, run="x", kind=kind)
        bus.deliver(Message("decision/request/a", ev, 0.0, 1, origin="attacker"))
        await clock.sleep(0.1)
        assert svc.summary()["refused"] == 1
        got = [m.event for m in (replies.get_nowait() for _ in range(len(replies))) if m is not None]
        await svc.stop()
        await bus.stop()
        return [e for e in got if isinstance(e, DecisionReply)]

    clock = VirtualClock()
    (reply,) = clock.run(main())
    assert reply.error.startswith("refused: ") and expected in reply.error, reply.error
    assert "\n" not in reply.error


def test_valid_contexts_pass_the_schema() -> None:
    from framework.decision.service import context_problem, feedback_problem

    assert context_problem(CTX.to_dict()) is None
    assert (
        context_problem(DecisionContext(RoundObservation(), ExpressiveState(), rounds_left=3).to_dict())
        is None
    )
    assert feedback_problem({**_feedback_ctx(), "label": "good"}) is None
    assert feedback_problem(_feedback_ctx()) is None


def test_deep_nesting_is_refused_before_use_and_fast() -> None:
    limits = JsonLimits()
    for payload in (
        b"[" * 200_000,
        b'{"a":' * 50_000,
        json.dumps([[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]),
        b"1" * 10_000,
        b"x" * 300_000,
    ):
        t0 = time.perf_counter()
        with pytest.raises(EventError):
            Message.from_json(payload, limits)
        assert time.perf_counter() - t0 < 20.0  # bounded (measured: well under 10 ms each)
    ok = envelope(GazeSample(direction="left"))
    assert Message.from_json(ok, limits).event == GazeSample(direction="left")


@pytest.mark.parametrize(
    "ev,fragment",
    [
        (GazeSample(direction="INJECTED"), "direction must be one of contact,"),
        (EmotionSample(emotion="rage"), "emotion must be one of angry,"),
        (EmotionSample(confidence=float("nan")), "confidence must be a number in [0, 1]"),
        (EmotionSample(confidence=-0.5), "confidence must be a number in [0, 1]"),
        (FacePosition(x=3.0), "x must be a number in [0, 1]"),
        (FacePosition(width="wide"), "width must be a number"),  # type: ignore[arg-type]
        (SilenceDetected(duration=-1.0), "duration must be a number in [0, 86400]"),
    ],
)
def test_perception_values_are_checked_when_decoded(ev: Any, fragment: str) -> None:
    """Before: a well-formed GazeSample with direction 'INJECTED' was accepted and logged."""
    with pytest.raises(EventError, match=re.escape(fragment)):
        Message.from_json(envelope(ev), JsonLimits())
    good = type(ev)()
    assert Message.from_json(envelope(good), JsonLimits()).event == good


def test_client_ids_are_safe_topic_levels() -> None:
    for bad in ("", "a/b", "a+b", "a#", "a\x01b", "a b", "$SYS", "x" * 200, "\ud800", 7, None, ["a"]):
        assert segment_problem(bad) is not None, bad
    for good in ("pepper-1", "hri-run-vm-1-0a1b2c3d4e5f", "robot.lab:3", "ünï"):
        assert segment_problem(good) is None
    with pytest.raises(ConfigError, match="client_id"):
        RemoteDecision(EventBus(), client_id="a/b")


# --------------------------------------------------------------------------- 2: bounded state
def _rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)


def test_per_client_state_is_bounded(small_model: Path) -> None:
    """1,000 client ids (the issue: +1.8 GB): at most max_clients are kept, idle ones expire,
    and the service grows by less than the documented bound (docs/security.md: 64 MB here)."""
    n = 1000

    async def main() -> tuple[int, int, dict[str, Any]]:
        bus = EventBus(clock)
        svc = DecisionService(bus, module="mpc", model=small_model, limits=ServiceLimits(client_idle_s=30.0))
        await svc.start()
        await bus.start()
        replies = bus.subscribe("decision/reply/#", maxsize=n + 10)
        for i in range(20):  # warm up: the first clients load what every client needs
            bus.publish_nowait(
                DecisionRequest(request_id="w", client=f"warm-{i}", context=CTX.to_dict(), run="r")
            )
        await clock.sleep(1.0)
        before = _rss_kb()
        for i in range(n):
            await bus.publish(DecisionRequest(request_id="r", client=f"c{i}", context=CTX.to_dict(), run="r"))
            if i % 50 == 49:
                await clock.sleep(0.01)
        await clock.sleep(1.0)
        grown = _rss_kb() - before
        kept = len(svc.summary()["clients"])
        answered = len(replies)
        await clock.sleep(60.0)  # idle expiry
        s = svc.summary()
        await svc.stop()
        await bus.stop()
        assert answered >= n, answered
        return grown, kept, s

    clock = VirtualClock()
    grown, kept, s = clock.run(main())
    assert kept <= ServiceLimits.max_clients, kept
    assert s["clients_created"] == n + 20 and s["clients_evicted"] >= n + 20 - ServiceLimits.max_clients
    assert s["clients"] == [] and s["clients_expired"] >= 1  # all idle for 60 s > 30 s: forgotten
    assert grown < 64 * 1024, f"grew by {grown / 1024:.1f} MB"


# --------------------------------------------------------------------------- 3: fairness
def test_a_flooding_client_cannot_push_another_into_the_fallback(broker: Broker, small_model: Path) -> None:
    """The issue: 2,000 requests/s from another client pushed 7 of 12 decisions into the fallback."""
    service = start_service(broker, "--model", str(small_model))
    flood = subprocess.Popen(
        [sys.executable, str(FLOOD_SCRIPT), broker.url, "flooder", "2000", "8000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    reasons: list[str] = []
    try:

        async def main() -> None:
            bus = EventBus(WallClock(), MqttTransport(broker.url))
            await bus.start()
            rd = RemoteDecision(bus, deadline_s=2.0)
            await rd.setup()
            await asyncio.sleep(0.5)  # the flood is on
            for _ in range(12):
                reasons.append((await rd.decide(CTX)).reason)
                await asyncio.sleep(0.05)
            await rd.shutdown()
            await bus.stop()

        wall(main())
        out, err = flood.communicate(timeout=60)
        assert flood.returncode == 0, err
    finally:
        if flood.poll() is None:
            flood.kill()
        stats, _ = stop_service(service)
    fallbacks = [r for r in reasons if r.startswith("fallback")]
    assert not fallbacks, fallbacks
    assert stats["per_client"]["flooder"]["decided"] > 0  # the flood was served too, within its share
    # (whether its excess also overflowed its own queue depends on how fast this machine is now)


# --------------------------------------------------------------------------- 4: one client id per run
def test_client_ids_are_unique_per_run_even_with_the_same_pid(monkeypatch: pytest.MonkeyPatch) -> None:
    from framework.app.session import SessionConfig, run_client_id

    monkeypatch.setattr(os, "getpid", lambda: 1)  # two containers, each PID 1
    cfg = SessionConfig(script=INTERVIEW)
    ids = {run_client_id(cfg) for _ in range(50)} | {unique_id("robot") for _ in range(50)}
    assert len(ids) == 100 and all(segment_problem(i) is None for i in ids)
    assert (
        run_client_id(SessionConfig(script=cfg.script, decision_options={"client_id": "pepper"})) == "pepper"
    )
    with pytest.raises(ConfigError, match="client_id"):
        run_client_id(SessionConfig(script=cfg.script, decision_options={"client_id": "pe/pper"}))


def test_two_runs_claiming_one_client_id_are_not_merged() -> None:
    """The issue: two robots both 'hri-run-1' were served as one client (one user model)."""

    async def main() -> None:
        bus = EventBus(clock)
        svc = DecisionService(bus, module="random")
        await svc.start()
        await bus.start()
        first = RemoteDecision(bus, client_id="pepper", deadline_s=1.0)
        second = RemoteDecision(bus, client_id="pepper", deadline_s=1.0)
        await first.setup()
        await second.setup()
        assert not (await first.decide(CTX)).reason.startswith("fallback")
        d = await second.decide(CTX)
        assert "client id 'pepper' is in use by another run" in d.reason and d.reason.startswith("fallback")
        assert not (await first.decide(CTX)).reason.startswith("fallback")
        s = svc.summary()
        assert s["per_client"]["pepper"]["decided"] == 2 and s["collisions"] >= 1
        await clock.sleep(ServiceLimits.client_idle_s + 1)  # the first run is gone: the id is free again
        assert not (await second.decide(CTX)).reason.startswith("fallback")
        await svc.stop()
        await bus.stop()

    clock = VirtualClock()
    clock.run(main())


def test_a_second_connection_with_the_same_mqtt_client_id_is_reported(broker: Broker) -> None:
    """Two processes with one MQTT client id take the connection from each other; this is
    reported (once) as an error on the local bus, and the reconnects slow down."""

    async def main() -> None:
        a = EventBus(WallClock(), MqttTransport(broker.url, client_id="twin"))
        await a.start()
        logs_a = a.subscribe("planner/log")
        b = EventBus(WallClock(), MqttTransport(broker.url, client_id="twin"))
        await b.start()
        logs_b = b.subscribe("planner/log")
        await wait_until(lambda: len(logs_a) + len(logs_b) > 0, timeout=60)
        got = [
            m.event.message for s in (logs_a, logs_b) for m in (s.get_nowait() for _ in range(len(s))) if m
        ]  # type: ignore[union-attr]
        assert any("with this client id" in t or "took over its session" in t for t in got), got
        await b.stop()
        await a.stop()

    wall(main())


# --------------------------------------------------------------------------- 5, 6: ACLs and identity
SERVICE_ACL = """
user svc
topic read hri/decision/request/+
topic write hri/decision/reply/+
topic write hri/planner/log
"""


def _acl_broker(tmp_path: Path, acl: str, users: dict[str, str]) -> Broker:
    (tmp_path / "acl").write_text(acl)
    b = Broker(tmp_path / "acl-broker", users=users, extra_config=f"acl_file {tmp_path / 'acl'}")
    b.start()
    return b


def test_a_broker_acl_denying_the_reply_topic_is_reported(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The issue: 12 of 12 decisions fell back with 'did not answer', no word about the ACL.

    Mosquitto 2.0.11 grants a subscription its ACL denies (SUBACK 'granted', nothing delivered), so
    the refusal shows on the service side (answered requests retried again and again) and in the
    robot's warning; a broker that reports the SUBACK failure fails the start instead."""
    acl = SERVICE_ACL + "\nuser robot\ntopic write hri/#\ntopic read hri/perception/#\n"
    b = _acl_broker(tmp_path, acl, {"svc": "svc-pw", "robot": "robot-pw"})
    try:

        async def main() -> None:
            sbus = EventBus(
                WallClock(), MqttTransport(b.url_with("svc", "svc-pw"), remote_topics=("decision/request/+",))
            )
            svc = DecisionService(sbus, module="random")
            await svc.start()
            await sbus.start()
            bus = EventBus(WallClock(), MqttTransport(b.url_with("robot", "robot-pw")))
            await bus.start()
            warnings = bus.subscribe("planner/log")
            rd = RemoteDecision(bus, deadline_s=1.5)
            await rd.setup()
            d = await rd.decide(CTX)
            assert d.reason.startswith("fallback")
            texts = [m.event.message for m in (warnings.get_nowait() for _ in range(len(warnings))) if m]  # type: ignore[union-attr]
            assert any(
                f"may this client read decision/reply/{rd.client}" in t and "ACL" in t for t in texts
            ), texts
            assert svc.summary()["unreachable_clients"] == 1
            await rd.shutdown()
            await bus.stop()
            await svc.stop()
            await sbus.stop()

        with caplog.at_level(logging.WARNING, logger="adaptive_hri.decision_service"):
            wall(main())
        assert any(
            "replies on decision/reply/" in r.getMessage() and "ACL" in r.getMessage() for r in caplog.records
        )
    finally:
        b.stop()


def test_a_broker_acl_denying_the_request_topic_is_reported(tmp_path: Path) -> None:
    acl = SERVICE_ACL + "\nuser robot\ntopic read hri/decision/reply/#\ntopic write hri/planner/#\n"
    b = _acl_broker(tmp_path, acl, {"svc": "svc-pw", "robot": "robot-pw"})
    try:

        async def main() -> None:
            bus = EventBus(WallClock(), MqttTransport(b.url_with("robot", "robot-pw")))
            await bus.start()
            warnings = bus.subscribe("planner/log")
            rd = RemoteDecision(bus, deadline_s=1.0)
            await rd.setup()
            d = await rd.decide(CTX)
            assert d.reason.startswith("fallback")
            refused = bus.transport.refusals()  # type: ignore[attr-defined]
            assert (
                list(refused) == [f"hri/decision/request/{rd.client}"]
                and "not authorized" in refused[f"hri/decision/request/{rd.client}"]
            )
            texts = [m.event.message for m in (warnings.get_nowait() for _ in range(len(warnings))) if m]  # type: ignore[union-attr]
            assert sum("refused publishing on hri/decision/request/" in t for t in texts) == 1, texts
            await rd.shutdown()
            await bus.stop()

        wall(main())
    finally:
        b.stop()


IDENTITY_ACL = (
    SERVICE_ACL
    + """
pattern write hri/decision/request/%c
pattern read hri/decision/reply/%c
"""
)


def test_the_broker_ties_a_request_to_its_sender(tmp_path: Path) -> None:
    """With per-client ACL patterns, robot A cannot send feedback or end_talk as robot B: not on
    B's topic (the broker refuses it), not on its own topic with B's name (the service refuses it)."""
    b = _acl_broker(tmp_path, IDENTITY_ACL, {"svc": "svc-pw", "alice": "a-pw", "bob": "b-pw"})
    try:

        async def main() -> None:
            sbus = EventBus(
                WallClock(),
                MqttTransport(
                    b.url_with("svc", "svc-pw"), remote_topics=("decision/request/+",), fair_receive=True
                ),
            )
            svc = DecisionService(sbus, module="random")
            await svc.start()
            await sbus.start()
            robots = []
            for user, pw, cid in (("alice", "a-pw", "robot-a"), ("bob", "b-pw", "robot-b")):
                bus = EventBus(WallClock(), MqttTransport(b.url_with(user, pw), client_id=cid))
                await bus.start()
                rd = RemoteDecision(bus, deadline_s=3.0)
                await rd.setup()
                robots.append((bus, rd))
            for _, rd in robots:
                assert not (await rd.decide(CTX)).reason.startswith("fallback")
            # Alice (as robot-a) forges bob's end of talk: on bob's topic, and on hers with bob's name.
            forged = DecisionRequest(
                request_id="forged",
                client="robot-b",
                context={"talk": 0},
                kind="end_talk",
                run=robots[1][1]._nonce,
            )
            async with aiomqtt.Client(
                "127.0.0.1",
                b.port,
                username="alice",
                password="a-pw",
                identifier="robot-a2",
                protocol=aiomqtt.ProtocolVersion.V5,
            ) as alice:
                await alice.publish("hri/decision/request/robot-b", envelope(forged), qos=1)
                await alice.publish(
                    "hri/decision/request/robot-a2", envelope(forged, "decision/request/robot-a2"), qos=1
                )
            await wait_until(lambda: sbus.transport.stats()["rejected"] >= 1)  # type: ignore[attr-defined]
            await asyncio.sleep(0.3)
            s = svc.summary()
            assert s["end_talks"] == 0 and s["per_client"]["robot-b"]["end_talks"] == 0, s
            assert sorted(s["clients"]) == ["robot-a", "robot-b"]
            for bus, rd in robots:
                await rd.shutdown()
                await bus.stop()
            await svc.stop()
            await sbus.stop()

        wall(main())
    finally:
        b.stop()


def test_events_injected_on_a_robots_topics_are_dropped(broker: Broker) -> None:
    """The issue: publishing on hri/perception/camera/gaze put planner/log and perception/sim/silence
    events on a robot's bus (dispatch by the envelope's topic, remote_topics bypassed)."""
    from framework.app.session import remote_topics

    async def main() -> None:
        bus = EventBus(
            WallClock(),
            MqttTransport(broker.url, client_id="robot-x", remote_topics=remote_topics("robot-x")),
        )
        await bus.start()
        seen = bus.subscribe("#")
        async with aiomqtt.Client("127.0.0.1", broker.port) as attacker:
            on = "hri/perception/camera/gaze"
            await attacker.publish(on, envelope(LogMessage(message="injected")), qos=1)
            await attacker.publish(on, envelope(SilenceDetected(duration=9.0)), qos=1)
            await attacker.publish(
                on, envelope(SilenceDetected(source="camera"), "perception/camera/gaze"), qos=1
            )
            await attacker.publish("hri/planner/log", envelope(LogMessage(message="injected")), qos=1)
            await attacker.publish(
                "hri/decision/reply/robot-y", envelope(DecisionReply(client="robot-y")), qos=1
            )
            # well-formed envelopes on the right topic, with values no camera produces
            await attacker.publish(on, envelope(GazeSample(source="camera", direction="INJECTED")), qos=1)
            emotion_on = "hri/perception/camera/emotion"
            for bad in (
                EmotionSample(source="camera", emotion="rage"),
                EmotionSample(source="camera", confidence=7.0),
            ):
                await attacker.publish(emotion_on, envelope(bad), qos=1)
            await attacker.publish(on, envelope(GazeSample(source="camera", direction="left")), qos=1)
            await wait_until(lambda: len(seen) >= 1)
            await asyncio.sleep(0.3)
        got = [m.event for m in (seen.get_nowait() for _ in range(len(seen))) if m is not None]
        assert got == [GazeSample(source="camera", direction="left")]
        stats = bus.transport.stats()  # type: ignore[attr-defined]
        assert stats["rejected"] == 3  # the rest: not subscribed
        assert stats["decode_errors"] == 3  # the invalid values: dropped and counted
        await bus.stop()

    wall(main())


# --------------------------------------------------------------------------- 8: passwords not in argv
def test_password_from_the_environment_or_a_file(tmp_path: Path) -> None:
    b = Broker(tmp_path / "secure", users={"svc": "Xyzzy-42"})
    b.start()
    try:
        env = {**os.environ, "HRI_BROKER_PASSWORD": "Xyzzy-42"}
        url = f"mqtt://svc@127.0.0.1:{b.port}"
        proc = subprocess.Popen(
            [*HRI, "serve", "decision", "--broker", url, "--module", "random"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO_ROOT,
            env=env,
        )
        assert proc.stdout is not None
        assert "decision service ready on mqtt://svc:***@127.0.0.1" in proc.stdout.readline()
        stats, _ = stop_service(proc)
        assert stats["requests"] == 0
        r = subprocess.run(
            [
                *HRI,
                "serve",
                "decision",
                "--broker",
                url,
                "--module",
                "random",
                "--password-file",
                str(tmp_path / "missing"),
            ],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=REPO_ROOT,
        )
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
        assert r.stderr.startswith("error: --password-file: password file") and "Xyzzy" not in r.stderr
    finally:
        b.stop()

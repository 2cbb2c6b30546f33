"""Event bus semantics: wildcards, ordering, isolation of failing subscribers, overflow
policies, unsubscribe, and the JSON round trip of every event type."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Coroutine
from typing import Any

import pytest

from framework.core.bus import EventBus, OverflowPolicy
from framework.core.clock import VirtualClock
from framework.core.errors import ConfigError
from framework.core.events import (
    ErrorEvent,
    Event,
    EventError,
    GazeSample,
    LogMessage,
    Message,
    OverflowEvent,
    SilenceDetected,
    SpeechStarted,
    event_types,
)
from framework.core.topics import matches, validate_pattern

CLOCK = VirtualClock()


def run(coro: Coroutine[Any, Any, Any]) -> Any:
    """Run on the shared virtual clock (the bus must use the clock that runs the loop)."""
    return CLOCK.run(coro)


def new_bus() -> EventBus:
    return EventBus(CLOCK)


async def settle(bus: EventBus, rounds: int = 20) -> None:
    for _ in range(rounds):
        await bus.clock.sleep(0)


# ----------------------------------------------------------------------------- wildcards
@pytest.mark.parametrize(
    ("pattern", "topic", "expected"),
    [
        ("perception/+/gaze", "perception/sim/gaze", True),
        ("perception/+/gaze", "perception/camera/gaze", True),
        ("perception/+/gaze", "perception/sim/emotion", False),
        ("perception/+/gaze", "perception/sim/x/gaze", False),
        ("perception/#", "perception/sim/gaze", True),
        ("perception/#", "perception", True),
        ("perception/#", "robot/pepper/state", False),
        ("#", "system/error", True),
        ("+/+/state", "robot/pepper/state", True),
        ("+", "robot/pepper", False),
        ("robot/pepper/state", "robot/pepper/state", True),
        ("robot/pepper", "robot/pepper/state", False),
    ],
)
def test_wildcard_matching(pattern: str, topic: str, expected: bool) -> None:
    assert matches(pattern, topic) is expected


@pytest.mark.parametrize("bad", ["", "a/#/b", "a/b#", "a+/b", "#/a"])
def test_invalid_patterns_are_rejected(bad: str) -> None:
    with pytest.raises(ConfigError):
        validate_pattern(bad)


def test_bus_routes_by_wildcard() -> None:
    async def main() -> dict[str, list[str]]:
        bus = new_bus()
        subs = {p: bus.subscribe(p) for p in ("perception/+/gaze", "perception/#", "#", "robot/#")}
        bus.publish_nowait(GazeSample(source="sim", direction="left"))
        bus.publish_nowait(GazeSample(source="camera", direction="up"))
        bus.publish_nowait(SpeechStarted(source="sim"))
        bus.publish_nowait(LogMessage(message="hi"))
        out = {}
        for p, s in subs.items():
            got = []
            while (m := s.get_nowait()) is not None:
                got.append(m.topic)
            out[p] = got
        return out

    got = run(main())
    assert got["perception/+/gaze"] == ["perception/sim/gaze", "perception/camera/gaze"]
    assert got["perception/#"] == [
        "perception/sim/gaze",
        "perception/camera/gaze",
        "perception/sim/speech_started",
    ]
    assert got["#"] == got["perception/#"] + ["planner/log"]
    assert got["robot/#"] == []


# ----------------------------------------------------------------------------- ordering
def test_ordering_per_topic_and_across_topics() -> None:
    async def main() -> tuple[list[int], list[int], list[str]]:
        bus = new_bus()
        seen_all: list[int] = []
        seen_gaze: list[int] = []
        topics: list[str] = []

        async def slow_all(m: Message) -> None:
            seen_all.append(m.seq)
            topics.append(m.topic)
            if m.seq % 7 == 0:
                await bus.clock.sleep(0.01)  # a handler that suspends keeps its order

        bus.on("#", slow_all)
        bus.on("perception/+/gaze", lambda m: seen_gaze.append(m.seq))
        await bus.start()
        for i in range(600):
            ev: Event = GazeSample(direction="left") if i % 2 else SpeechStarted()
            await bus.publish(ev)
            if i % 50 == 0:
                await bus.clock.sleep(0)
        await bus.clock.sleep(10)
        await bus.stop()
        return seen_all, seen_gaze, topics

    seen_all, seen_gaze, topics = run(main())
    assert seen_all == list(range(1, 601))
    assert seen_gaze == list(range(2, 601, 2))
    assert topics[:2] == ["perception/sim/speech_started", "perception/sim/gaze"]


# ----------------------------------------------------------------------------- isolation
def test_failing_subscriber_publishes_error_and_others_continue() -> None:
    async def main() -> tuple[list[int], list[int], list[ErrorEvent]]:
        bus = new_bus()
        good: list[int] = []
        bad_seen: list[int] = []
        errors: list[ErrorEvent] = []

        def bad(m: Message) -> None:
            bad_seen.append(m.seq)
            if m.seq % 2 == 0:
                raise RuntimeError(f"boom {m.seq}")

        bus.on("perception/#", bad, name="bad-one")
        bus.on("perception/#", lambda m: good.append(m.seq))
        bus.on("system/error", lambda m: errors.append(m.event))  # type: ignore[arg-type]
        await bus.start()
        for _ in range(6):
            await bus.publish(GazeSample())
        await settle(bus)
        await bus.stop()
        return good, bad_seen, errors

    good, bad_seen, errors = run(main())
    assert good == [1, 2, 3, 4, 5, 6]
    assert bad_seen == [1, 2, 3, 4, 5, 6]  # the failing handler keeps receiving
    assert [e.message for e in errors] == [
        "RuntimeError: boom 2",
        "RuntimeError: boom 4",
        "RuntimeError: boom 6",
    ]
    assert all(e.source == "bad-one" and e.topic_of_event == "perception/sim/gaze" for e in errors)


def test_failing_async_subscriber_is_isolated_too() -> None:
    async def main() -> tuple[int, int]:
        bus = new_bus()
        errors: list[Message] = []
        ok: list[Message] = []

        async def bad(m: Message) -> None:
            await bus.clock.sleep(0.1)
            raise ValueError("nope")

        bus.on("perception/#", bad)
        bus.on("perception/#", ok.append)
        bus.on("system/error", errors.append)
        await bus.start()
        for _ in range(3):
            bus.publish_nowait(SilenceDetected(duration=1.0))
        await bus.clock.sleep(1)
        await bus.stop()
        return len(ok), len(errors)

    assert run(main()) == (3, 3)


# ----------------------------------------------------------------------------- overflow
Filled = tuple[list[str], int, list[OverflowEvent]]


def _fill(policy: OverflowPolicy, n: int = 10, maxsize: int = 4) -> Filled:
    async def main() -> tuple[list[str], int, list[OverflowEvent]]:
        bus = new_bus()
        sub = bus.subscribe("perception/#", maxsize=maxsize, policy=policy, name="slow")
        overflow = bus.subscribe("system/overflow")
        for i in range(n):
            bus.publish_nowait(SpeechStarted(source=f"s{i}"))
        got = []
        while (m := sub.get_nowait()) is not None:
            got.append(m.event.source)  # type: ignore[attr-defined]
        events = []
        while (o := overflow.get_nowait()) is not None:
            events.append(o.event)
        return got, sub.dropped, events  # type: ignore[return-value]

    return run(main())


def test_overflow_drop_oldest_keeps_the_newest() -> None:
    got, dropped, events = _fill(OverflowPolicy.DROP_OLDEST)
    assert got == ["s6", "s7", "s8", "s9"]
    assert dropped == 6
    assert [(e.subscriber, e.dropped, e.policy) for e in events] == [("slow", 1, "drop_oldest")]


def test_overflow_drop_newest_keeps_the_oldest() -> None:
    got, dropped, events = _fill(OverflowPolicy.DROP_NEWEST)
    assert got == ["s0", "s1", "s2", "s3"]
    assert dropped == 6
    assert events[0].policy == "drop_newest"


def test_overflow_reports_at_1_10_100() -> None:
    _, dropped, events = _fill(OverflowPolicy.DROP_NEWEST, n=205, maxsize=2)
    assert dropped == 203
    assert [e.dropped for e in events] == [1, 10, 100]


def test_overflow_block_applies_back_pressure() -> None:
    async def main() -> tuple[list[float], list[int], int]:
        bus = new_bus()
        sub = bus.subscribe("perception/#", maxsize=2, policy="block")
        publish_times: list[float] = []
        received: list[int] = []

        async def producer() -> None:
            for _ in range(6):
                await bus.publish(GazeSample())
                publish_times.append(bus.clock.now())

        async def consumer() -> None:
            for _ in range(6):
                await bus.clock.sleep(1.0)  # a slow subscriber
                received.append((await sub.get()).seq)

        await bus.start()
        import asyncio

        await asyncio.gather(producer(), consumer())
        # publish_nowait cannot wait: with a full queue it drops the new message
        bus.publish_nowait(GazeSample())
        bus.publish_nowait(GazeSample())
        bus.publish_nowait(GazeSample())
        return publish_times, received, sub.dropped

    times, received, dropped = run(main())
    assert received == [1, 2, 3, 4, 5, 6]  # nothing lost
    t0 = times[0]
    times = [round(t - t0, 6) for t in times]
    assert times[:2] == [0.0, 0.0]  # room for two
    assert times[2:] == [1.0, 2.0, 3.0, 4.0]  # then the producer waits for the consumer
    assert dropped == 1


def test_subscription_maxsize_must_be_positive() -> None:
    async def main() -> None:
        new_bus().subscribe("#", maxsize=0)

    with pytest.raises(ValueError):
        run(main())


# ----------------------------------------------------------------------------- unsubscribe
def test_unsubscribe_stops_delivery_and_ends_iteration() -> None:
    async def main() -> tuple[list[int], list[int], list[int]]:
        import asyncio

        bus = new_bus()
        sub = bus.subscribe("perception/#")
        iterated: list[int] = []
        handled: list[int] = []

        async def consume() -> None:
            async for m in sub:
                iterated.append(m.seq)

        task = asyncio.get_running_loop().create_task(consume())
        hsub = bus.on("perception/#", lambda m: handled.append(m.seq))
        await bus.start()
        await bus.publish(GazeSample())
        await bus.publish(GazeSample())
        await settle(bus)
        sub.close()
        bus.unsubscribe(hsub)
        await bus.publish(GazeSample())
        await asyncio.wait_for(task, 1.0)  # iteration ended by close()
        await settle(bus)
        return iterated, handled, [s["received"] for s in bus.stats().values()]

    iterated, handled, remaining = run(main())
    assert iterated == [1, 2]
    assert handled == [1, 2]
    assert remaining == []  # nobody is subscribed any more


# ----------------------------------------------------------------------------- JSON
def _example_value(f: dataclasses.Field[Any]) -> Any:
    default: Any = f.default
    if default is dataclasses.MISSING:
        default = f.default_factory()  # type: ignore[operator]
    if isinstance(default, bool):
        return not default
    if isinstance(default, int):
        return default + 3
    if isinstance(default, float):
        return default + 0.25
    if isinstance(default, str):
        return (default or "x") + "-é"
    if isinstance(default, dict):
        return {"k": [1, 2.5, "v"], "n": None}
    if default is None:
        return "set"
    return default


@pytest.mark.parametrize("name", sorted(event_types()))
def test_json_round_trip_of_every_event_type(name: str) -> None:
    cls = event_types()[name]
    example = {f.name: _example_value(f) for f in dataclasses.fields(cls)}
    example.update({k: allowed[-1] for k, allowed in cls.CHOICES.items()})  # values in their domain
    example.update({k: hi for k, (lo, hi) in cls.RANGES.items() if not lo <= example[k] <= hi})
    for ev in (cls(), cls(**example)):
        m = Message(topic=ev.topic, event=ev, time=12.345678, seq=7, origin="robot-1")
        text = m.to_json(timings=True)  # every field, wall-clock measurements too
        back = Message.from_json(text)
        assert back == m
        assert back.to_json(timings=True) == text
        without = json.loads(m.to_json())["data"]  # the reproducible envelope leaves them out
        assert set(without) == {f.name for f in dataclasses.fields(cls)} - cls.WALL_CLOCK
        d = json.loads(text)
        assert d["type"] == name and d["v"] == 1 and d["t"] == 12.345678


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("not json", "not JSON"),
        ('{"v": 2, "type": "GazeSample", "data": {}}', "version 2"),
        ('{"v": 1, "type": "Nope", "data": {}}', "unknown event type 'Nope'"),
        ('{"v": 1, "type": "GazeSample", "data": {"bogus": 1}}', "unknown fields ['bogus']"),
        ('{"v": 1, "type": "GazeSample", "data": []}', "'data' must be an object"),
        ("[1, 2]", "envelope must be a JSON object"),
    ],
)
def test_bad_envelopes_are_rejected(text: str, fragment: str) -> None:
    with pytest.raises(EventError, match=None) as info:
        Message.from_json(text)
    assert fragment in str(info.value)

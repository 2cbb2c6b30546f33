"""The NAOqi backend over libqi on loopback, next to the same operations in process.

* ``naoqi_call_ms_median`` / ``_p99`` - one NAOqi call awaited through the backend's asyncio
  bridge (``ALTextToSpeech.getVolume()``), a real libqi socket on 127.0.0.1. Target: median <= 1 ms.
* ``naoqi_action_ms_median`` / ``_p99`` - ``NaoqiRobot.apply_adaptive("louder" | "quieter")``: one
  setter (``setVolume``), the ``AdaptiveHRI/AdaptiveAction`` announcement and three bus events.
  ``sim_action_ms_*`` is ``SimulatedPepper.apply_adaptive`` on the same kind of bus (no robot).
* ``naoqi_event_ms_median`` / ``_p99`` - perception: the robot raises ALMemory ``SpeechDetected``
  -> libqi signal -> the event loop -> ``SpeechStarted`` delivered to a bus subscriber. Target:
  median <= 1 ms. ``bus_event_ms_*`` is a bus publish -> subscriber alone.

The robot is the stand-in (:mod:`simulator.standin`) in this process: its services answer on
libqi's threads, so they share this interpreter's GIL with the run (a real robot answers in C++ on
its own CPU: its figures on loopback would be lower; over Wi-Fi the network adds to them). Without
``qi`` (no wheel for this platform) only ``naoqi_available: 0`` and the in-process figures are
reported.
"""

from __future__ import annotations

import asyncio
import os
import statistics
import time
from collections.abc import Awaitable, Callable
from typing import Any

CALL_TARGET_MS = 1.0
EVENT_TARGET_MS = 1.0
ACTIONS = ("louder", "quieter")


def _stats(seconds: list[float]) -> tuple[float, float]:
    ms = sorted(s * 1000.0 for s in seconds)
    p99 = ms[min(len(ms) - 1, int(round(0.99 * (len(ms) - 1))))]
    return statistics.median(ms), p99


async def _timed(n: int, op: Callable[[int], Awaitable[Any]]) -> list[float]:
    out: list[float] = []
    for i in range(n):
        t0 = time.perf_counter()
        await op(i)
        out.append(time.perf_counter() - t0)
    return out


async def _deliveries(n: int, bus: Any, topic: str, fire: Callable[[], Awaitable[float]]) -> list[float]:
    """``n`` times: ``fire()`` (which returns when it raised the event) and the delay until a bus
    subscriber of ``topic`` gets the event."""
    loop = asyncio.get_running_loop()
    got: list[asyncio.Future[float]] = []

    def on_event(msg: Any) -> None:
        if got and not got[-1].done():
            got[-1].set_result(time.perf_counter())

    sub = bus.on(topic, on_event, name="bench")
    out: list[float] = []
    try:
        for _ in range(n):
            got.append(loop.create_future())
            t0 = await fire()
            out.append(await asyncio.wait_for(got[-1], 10.0) - t0)
    finally:
        sub.close()
    return out


async def _naoqi(n: int) -> dict[str, float]:
    from framework.core.bus import EventBus
    from framework.core.clock import WallClock
    from framework.robots.naoqi.config import NaoqiConfig
    from framework.robots.naoqi.robot import NaoqiRobot
    from simulator.standin import ScriptedPersonDriver, StandInRobot

    standin = StandInRobot(ScriptedPersonDriver([]))
    standin.start("tcp://127.0.0.1:0")
    clock = WallClock()
    bus = EventBus(clock)
    await bus.start()
    # no periodic polling, so that it does not mix into the figures
    robot = NaoqiRobot(
        "naoqi+tcp://" + standin.url.split("://", 1)[1],
        NaoqiConfig(gaze_rate_hz=0.01, emotion_rate_hz=0.01, face_lost_after_s=None),
    )
    figures: dict[str, float] = {}
    try:
        await robot.setup(bus, clock)
        await robot.start_talk(0, "stare")  # stare: no timed head movements
        await _timed(20, lambda i: robot.bridge.call("ALTextToSpeech", "getVolume"))  # warm-up
        med, p99 = _stats(await _timed(n, lambda i: robot.bridge.call("ALTextToSpeech", "getVolume")))
        figures.update(naoqi_call_ms_median=med, naoqi_call_ms_p99=p99)
        med, p99 = _stats(await _timed(n, lambda i: robot.apply_adaptive(ACTIONS[i % 2])))
        figures.update(naoqi_action_ms_median=med, naoqi_action_ms_p99=p99)
        perception = robot.perception
        assert perception is not None and standin.services.memory is not None
        memory = standin.services.memory

        def raise_on_the_robot() -> float:  # on a thread of its own, as the robot's side raises it
            t0 = time.perf_counter()
            memory.emit("SpeechDetected", 1)
            return t0

        async def speech_detected() -> float:
            perception.user_speaking = False  # every event is a new utterance
            return await asyncio.to_thread(raise_on_the_robot)

        med, p99 = _stats(await _deliveries(n, bus, "perception/+/speech_started", speech_detected))
        figures.update(naoqi_event_ms_median=med, naoqi_event_ms_p99=p99)
    finally:
        await robot.shutdown()
        await bus.stop()
        standin.stop()
    return figures


async def _in_process(n: int) -> dict[str, float]:
    from framework.core.bus import EventBus
    from framework.core.clock import WallClock
    from framework.core.events import SpeechStarted
    from simulator.live.pepper import SimulatedPepper

    bus = EventBus(WallClock())
    await bus.start()
    sim = SimulatedPepper()
    figures: dict[str, float] = {}
    try:
        await sim.setup(bus, WallClock())
        med, p99 = _stats(await _timed(n, lambda i: sim.apply_adaptive(ACTIONS[i % 2])))
        figures.update(sim_action_ms_median=med, sim_action_ms_p99=p99)

        async def publish() -> float:
            t0 = time.perf_counter()
            bus.publish_nowait(SpeechStarted(source="sim"))
            return t0

        med, p99 = _stats(await _deliveries(n, bus, "perception/+/speech_started", publish))
        figures.update(bus_event_ms_median=med, bus_event_ms_p99=p99)
    finally:
        await sim.shutdown()
        await bus.stop()
    return figures


def run(quick: bool = False) -> dict[str, float]:
    from framework.core.clock import WallClock
    from framework.robots.naoqi.bridge import qi_supported_here
    from framework.robots.naoqi.errors import QiUnavailable

    os.environ.setdefault("QI_LOG_LEVEL", "error")
    n = 100 if quick else 500
    figures = WallClock().run(_in_process(n))
    if not qi_supported_here():
        return {"naoqi_available": 0.0, **figures}
    try:
        figures.update(WallClock().run(_naoqi(n)))
    except QiUnavailable:
        return {"naoqi_available": 0.0, **figures}
    figures["naoqi_available"] = 1.0
    figures["naoqi_call_ms_median_target"] = CALL_TARGET_MS
    figures["naoqi_call_ms_median_target_met"] = float(figures["naoqi_call_ms_median"] <= CALL_TARGET_MS)
    figures["naoqi_event_ms_median_target"] = EVENT_TARGET_MS
    figures["naoqi_event_ms_median_target_met"] = float(figures["naoqi_event_ms_median"] <= EVENT_TARGET_MS)
    return figures

"""Core benchmarks: the event bus and a whole interview in virtual time.

* ``bus_events_per_s`` - events published per second on an in-process bus with 3 handler
  subscribers (every event delivered to all 3 and handled); target >= 200,000.
* ``interview_wall_s`` - wall seconds for ``activity_scripts/job_interview.yaml`` (12 questions)
  on the simulated Pepper in virtual time with the random decision module, no transcript, with
  the JSON Lines log written (median of several runs); target <= 0.2 s.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
INTERVIEW = ROOT / "activity_scripts" / "job_interview.yaml"

BUS_TARGET = 200_000.0
INTERVIEW_TARGET = 0.2


def bus_events_per_s(n: int) -> float:
    from framework.core.bus import EventBus
    from framework.core.clock import VirtualClock
    from framework.core.events import GazeSample, Message

    clock = VirtualClock()

    async def main() -> float:
        bus = EventBus(clock)
        counts = [0, 0, 0]

        def make(i: int):  # noqa: ANN202
            def handler(m: Message) -> None:
                counts[i] += 1

            return handler

        for i in range(3):
            bus.on("perception/+/gaze", make(i), maxsize=4096)
        await bus.start()
        ev = GazeSample(direction="left")
        t0 = time.perf_counter()
        batch = 1000
        for start in range(0, n, batch):
            for _ in range(min(batch, n - start)):
                bus.publish_nowait(ev)
            await clock.sleep(0)
        while min(counts) < n:
            await clock.sleep(0)
        elapsed = time.perf_counter() - t0
        await bus.stop()
        return n / elapsed

    return clock.run(main())


def interview_wall_s(runs: int) -> float:
    from framework.app.session import SessionConfig, run_session

    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(runs + 1):
            cfg = SessionConfig(
                script=INTERVIEW, seed=i, decision="random", transcript=False, log=Path(tmp) / f"run{i}.jsonl"
            )
            t0 = time.perf_counter()
            result = run_session(cfg)
            elapsed = time.perf_counter() - t0
            if not result.ok:
                raise RuntimeError(f"interview run {i} did not complete: {result.talks[-1].error}")
            if i:  # the first run warms up imports and caches
                times.append(elapsed)
    return statistics.median(times)


def run(quick: bool = False) -> dict[str, float]:
    bus = max(bus_events_per_s(50_000 if quick else 300_000) for _ in range(1 if quick else 3))
    interview = interview_wall_s(3 if quick else 10)
    return {
        "bus_events_per_s": bus,
        "bus_events_per_s_target": BUS_TARGET,
        "bus_events_per_s_target_met": float(bus >= BUS_TARGET),
        "interview_wall_s": interview,
        "interview_wall_s_target": INTERVIEW_TARGET,
        "interview_wall_s_target_met": float(interview <= INTERVIEW_TARGET),
    }

"""Clocks: virtual time jumps (no wall time), timeouts, determinism; wall clock with speed."""

from __future__ import annotations

import asyncio
import time

import pytest

from framework.core.clock import VirtualClock, WallClock


def test_virtual_sleep_costs_no_wall_time() -> None:
    clock = VirtualClock()

    async def main() -> float:
        await clock.sleep(3600.0)
        await clock.sleep(0.5)
        return clock.now()

    t0 = time.perf_counter()
    assert clock.run(main()) == pytest.approx(3600.5)
    assert time.perf_counter() - t0 < 60.0  # an hour of virtual time is not waited for


def test_virtual_concurrent_sleeps_wake_in_time_order() -> None:
    clock = VirtualClock()
    woke: list[tuple[str, float]] = []

    async def sleeper(name: str, s: float) -> None:
        await clock.sleep(s)
        woke.append((name, round(clock.now(), 9)))

    async def main() -> None:
        await asyncio.gather(sleeper("c", 3.0), sleeper("a", 1.0), sleeper("b", 2.0), sleeper("a2", 1.0))

    clock.run(main())
    assert woke == [("a", 1.0), ("a2", 1.0), ("b", 2.0), ("c", 3.0)]


def test_virtual_timeout_fires_at_its_virtual_time() -> None:
    clock = VirtualClock()

    async def main() -> float:
        with pytest.raises(TimeoutError):
            async with clock.timeout(5.0):
                await clock.sleep(100.0)
        return clock.now()

    assert clock.run(main()) == pytest.approx(5.0)


def test_virtual_wait_for_returns_before_the_timeout() -> None:
    clock = VirtualClock()

    async def work() -> str:
        await clock.sleep(2.0)
        return "done"

    async def main() -> tuple[str, float]:
        result = await clock.wait_for(work(), 10.0)
        return result, clock.now()

    assert clock.run(main()) == ("done", pytest.approx(2.0))


def test_virtual_clock_negative_sleep_is_zero_and_run_blocking_is_inline() -> None:
    clock = VirtualClock(start=100.0)

    async def main() -> tuple[float, int, float]:
        await clock.sleep(-3)
        before = clock.now()
        value = await clock.run_blocking(lambda x: x * 2, 21)
        return before, value, clock.now()

    assert clock.run(main()) == (0.0, 42, 0.0)


def test_virtual_runs_are_deterministic() -> None:
    def trace() -> list[float]:
        clock = VirtualClock()
        times: list[float] = []

        async def ticker(period: float, n: int) -> None:
            for _ in range(n):
                await clock.sleep(period)
                times.append(clock.now())

        async def main() -> None:
            await asyncio.gather(ticker(0.3, 20), ticker(0.7, 10), ticker(1.1, 5))

        clock.run(main())
        return times

    assert trace() == trace()


def test_wall_clock_speed_scales_sleep_and_now() -> None:
    clock = WallClock(speed=50.0)

    async def main() -> tuple[float, float]:
        t0 = time.perf_counter()
        await clock.sleep(1.0)  # 20 ms of wall time
        return time.perf_counter() - t0, clock.now()

    wall, now = clock.run(main())
    assert 0.015 <= wall < 30.0  # at least the scaled 20 ms; a busy machine may add any delay
    assert 0.9 <= now < 25.0


def test_wall_clock_timeout_in_clock_seconds() -> None:
    clock = WallClock(speed=100.0)

    async def main() -> float:
        t0 = time.perf_counter()
        with pytest.raises(TimeoutError):
            async with clock.timeout(2.0):  # 20 ms wall
                await clock.sleep(1000.0)
        return time.perf_counter() - t0

    assert 0.015 <= clock.run(main()) < 30.0  # the scaled 20 ms, never the 1000 s


def test_wall_clock_run_blocking_keeps_the_loop_running() -> None:
    clock = WallClock(speed=1.0)
    ticks: list[int] = []

    async def ticker() -> None:
        for i in range(5):
            ticks.append(i)
            await clock.sleep(0.005)

    async def main() -> int:
        task = asyncio.get_running_loop().create_task(ticker())
        await clock.run_blocking(time.sleep, 0.2)
        during = len(ticks)
        await task
        return during

    assert clock.run(main()) == 5  # the ticker ran while the blocking call was in its thread
    assert ticks == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("speed", [0.0, -1.0])
def test_wall_clock_rejects_non_positive_speed(speed: float) -> None:
    with pytest.raises(ValueError):
        WallClock(speed=speed)

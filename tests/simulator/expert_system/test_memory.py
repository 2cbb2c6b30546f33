"""No memory growth over a long expert-system run (36,000 samples, the paper's dataset size)."""

from __future__ import annotations

import gc
import resource
import tracemalloc

from simulator.batch.datasets import _Job, simulate_chunk
from simulator.expert_system.engine import engine_for, rules_path


def _rss_kb() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # pragma: no cover


def test_engine_memory_is_bounded_over_a_long_run() -> None:
    """RSS and live Python objects stay flat over 6,000 evaluations on one engine (the 36,000-sample
    check runs in the base-dataset test, on the generation workers)."""
    engine = engine_for(rules_path("talkative"))
    from simulator.batch.datasets import replay_simulation

    samples = [s for sim in range(20) for s in replay_simulation(sim, seed=99).samples]
    assert len(samples) == 240

    def run(n_rounds: int) -> None:
        for _ in range(n_rounds):
            for s in samples:
                engine.judge(s.before, s.robot_before, s.action, s.after)

    run(5)  # warm-up
    gc.collect()
    rss0, objects0 = _rss_kb(), len(gc.get_objects())
    run(25)  # 6,000 samples
    gc.collect()
    rss1, objects1 = _rss_kb(), len(gc.get_objects())
    # durable keeps ~1 MB per live session: one leaked session per sample would be ~6 GB here
    assert rss1 - rss0 < 4_000, f"RSS grew by {rss1 - rss0} kB"
    assert objects1 - objects0 < 1_000, f"{objects1 - objects0} more live Python objects"


def test_tracemalloc_short_run_is_flat() -> None:
    """Python-level allocations of the engine do not accumulate (tracemalloc over 1,200 samples)."""
    from simulator.batch.datasets import replay_simulation

    engine = engine_for(rules_path("talkative"))
    samples = [s for sim in range(10) for s in replay_simulation(sim, seed=98).samples]
    for s in samples:
        engine.judge(s.before, s.robot_before, s.action, s.after)
    tracemalloc.start()
    snap0 = tracemalloc.take_snapshot()
    for _ in range(10):
        for s in samples:
            engine.judge(s.before, s.robot_before, s.action, s.after)
    gc.collect()
    snap1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    growth = sum(st.size_diff for st in snap1.compare_to(snap0, "filename"))
    assert growth < 200_000, f"Python heap grew by {growth} bytes over 1,200 samples"


def test_generation_chunk_does_not_accumulate_engines() -> None:
    from simulator.expert_system import engine as engine_mod

    simulate_chunk(_Job("talkative", None, 0, 0, 2, None, None))
    n = len(engine_mod._ENGINES)
    simulate_chunk(_Job("talkative", None, 0, 2, 2, None, None))
    assert len(engine_mod._ENGINES) == n

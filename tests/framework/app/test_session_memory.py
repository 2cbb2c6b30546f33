"""Long studies run in flat memory (issue 11): memory grew by ~35 kB per talk with ``--decision
random`` (every talk's full record was kept). Measured with tracemalloc (allocations, not
speed): the peak of 120 talks may exceed the peak of 20 talks by far less than 100 talks' worth
of records."""

from __future__ import annotations

import gc
import tracemalloc

from framework.app.session import KEEP_TALKS, Session, SessionConfig, SessionResult
from tests.support.paths import INTERVIEW

SCRIPT = INTERVIEW


def _run(talks: int) -> SessionResult:
    cfg = SessionConfig(script=SCRIPT, decision="random", talks=talks, transcript=False)
    return Session(cfg).run()


def _peak(talks: int) -> tuple[int, SessionResult]:
    gc.collect()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    result = _run(talks)
    return tracemalloc.get_traced_memory()[1] - base, result


def test_memory_does_not_grow_with_the_number_of_talks() -> None:
    _run(2)  # imports, caches
    tracemalloc.start(1)
    try:
        short, r_short = _peak(20)
        del r_short
        long, result = _peak(120)
    finally:
        tracemalloc.stop()
    assert result.ok and len(result.outcomes) == 120 and len(result.talks) == KEEP_TALKS
    assert sum(o.rounds for o in result.outcomes) == 120 * 13
    assert all(len(o.rewards) == 12 for o in result.outcomes)
    # before: +35 kB per talk, i.e. ~3.5 MB more for 100 more talks
    assert long - short < 1024 * 1024, (short, long)

"""Fixtures of the operator console's tests: a scoring decision module, a recorded run of two
talks, and Debian's Chromium under playwright."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from framework.decision.module import DECISION_MODULES
from tests.support.console_kit import CHROMIUM, CHROMIUM_ARGS, DEADLINE_S, ScoringDecision, recorded_run


@pytest.fixture(scope="module")
def scoring() -> Iterator[str]:
    """:class:`ScoringDecision` registered as a decision module (its name) for a test module."""
    DECISION_MODULES.register(ScoringDecision.name, ScoringDecision, replace=True)
    yield ScoringDecision.name
    DECISION_MODULES.unregister(ScoringDecision.name)


@pytest.fixture(scope="module")
def two_talks(tmp_path_factory: pytest.TempPathFactory, scoring: str) -> Path:
    """The log of two talks of the job interview with :class:`ScoringDecision` (it scores every
    candidate and adapts between talks), once per test module."""
    return recorded_run(tmp_path_factory.mktemp("recorded") / "two-talks.jsonl", talks=2)


@pytest.fixture(scope="module")
def chromium() -> Iterator[Any]:
    """Debian's Chromium under playwright (one browser per module; a context per test)."""
    from playwright.sync_api import expect, sync_playwright

    expect.set_options(timeout=DEADLINE_S * 1000)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield browser
        browser.close()

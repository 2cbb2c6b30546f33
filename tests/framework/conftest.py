"""Fixtures of the framework's tests in several layers: a real Mosquitto broker (MQTT transport,
decision service, perception over MQTT) and a small real user model (what a run's MPC or the
decision service loads)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.model_data import small_model_file
from tests.support.mosquitto import Broker


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[Broker]:
    """A started Mosquitto on a free loopback port (anonymous access), stopped afterwards; the test
    is skipped where mosquitto is not installed."""
    b = Broker(tmp_path / "broker")
    b.start()
    yield b
    b.stop()


@pytest.fixture(scope="module")
def small_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small real LightGBM user model trained on 40 simulated interviews (a few seconds), once
    per test module."""
    return small_model_file(tmp_path_factory.mktemp("model"))

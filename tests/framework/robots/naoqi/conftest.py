"""Fixtures of the NAOqi backend's tests: the stand-in Pepper over real libqi on loopback."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from simulator.standin import StandInRobot


@pytest.fixture
def standin() -> Iterator[StandInRobot]:
    """A started in-process stand-in robot (a scripted person without reactions), stopped afterwards."""
    # imported here: tests.support.naoqi_standin skips where qi has no wheel, and the URL and CLI
    # tests of this folder run everywhere
    from tests.support.naoqi_standin import running_standin

    with running_standin() as robot:
        yield robot

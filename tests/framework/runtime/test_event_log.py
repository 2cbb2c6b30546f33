"""The JSONL event log writer: strict JSON on every line."""

from __future__ import annotations

import json
import math
from pathlib import Path

from framework.core.events import ErrorEvent, HeadMoved, LogMessage, Message
from framework.runtime.event_log import EventLogWriter, read_log


def _strict(token: str) -> object:
    raise AssertionError(f"non-JSON token {token} in the log")


def test_an_event_with_a_nan_is_logged_as_an_error_event_and_the_log_is_strict_json(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    with EventLogWriter(path) as log:
        log.write(Message("planner/log", LogMessage(message="before"), 1.0, 1, "local"))
        log.write(Message("robot/pepper/head", HeadMoved(yaw=math.nan, pitch=math.inf), 2.0, 2, "local"))
        log.write(Message("planner/log", LogMessage(message="after"), 3.0, 3, "local"))
    assert log.count == 3 and log.refused == 1
    lines = path.read_text().splitlines()
    for line in lines:
        json.loads(line, parse_constant=_strict)
    before, refused, after = read_log(path)
    assert isinstance(before.event, LogMessage) and isinstance(after.event, LogMessage)
    assert isinstance(refused.event, ErrorEvent)
    assert (refused.time, refused.seq, refused.origin) == (2.0, 2, "local")
    assert refused.event.source == "event-log" and refused.event.topic_of_event == "robot/pepper/head"
    assert refused.event.message.startswith("HeadMoved not logged: pitch, yaw not a finite number")

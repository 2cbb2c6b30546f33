"""The transcript's rendering of single events (no run needed)."""

from __future__ import annotations

import io

from rich.console import Console

from framework.core.events import ActivityStarted, DecisionMade, FeedbackScored, HeadMoved, Message
from framework.runtime.transcript import Transcript


def _render(*events: object) -> str:
    buf = io.StringIO()
    transcript = Transcript(Console(file=buf, width=200, color_system=None))
    for i, ev in enumerate(events):
        transcript.handle(Message(topic="t", event=ev, time=float(i), seq=i))  # type: ignore[arg-type]
    transcript.print_summary()
    return buf.getvalue()


def test_no_negative_zero_anywhere() -> None:
    text = _render(
        ActivityStarted(name="a"),
        HeadMoved(yaw=-0.001, pitch=-0.004),
        DecisionMade(module="m", action="louder", scores={"louder": -0.001, "nothing": -0.0001}),
        FeedbackScored(action="louder", reward=-0.0001, label="neutral"),
    )
    assert "-0.0" not in text and "-0%" not in text, text
    assert "looks at yaw +0.00, pitch +0.00" in text
    assert "reward +0.000" in text and "louder +0.00" in text

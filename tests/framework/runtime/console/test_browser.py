"""The operator console in a real headless Chromium (Debian's ``chromium``, driven by playwright):
a live simulated interview taken over from the page, the token, and a replay with the slider.

Few tests, each covering a whole use: the suite's time matters. ``HRI_CONSOLE_SCREENSHOTS=DIR``
saves the screenshots docs/console.md uses.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from framework.app.session import SessionConfig
from framework.core.events import (
    ActionExecuted,
    DecisionMade,
    FeedbackScored,
    HeadMoved,
    OperatorCommand,
    OperatorDecision,
    RobotSpeechStarted,
)
from framework.runtime.console.config import ConsoleConfig
from framework.runtime.event_log import read_log
from tests.support.console_kit import (
    DEADLINE_S,
    SessionThread,
    needs_chromium,
    open_page,
    screenshot,
    wait_js,
)
from tests.support.paths import INTERVIEW, REPO_ROOT

pytestmark = needs_chromium
#: Fast enough to finish an interview (741 s of clock time) in seconds, slow enough that the
#: page keeps up: a decision about every 0.7 s of wall time.
SPEED = 80.0


def history(page: Any) -> int:
    return int(page.locator("#history li").count())


def test_an_operator_takes_over_a_live_interview_from_the_page(
    chromium: Any, tmp_path: Path, scoring: str
) -> None:
    from playwright.sync_api import expect

    log = tmp_path / "run.jsonl"
    console = ConsoleConfig(port=0, confirm_deadline_s=120, wait_for_viewer=True)
    cfg = SessionConfig(
        script=INTERVIEW,
        seed=0,
        decision=scoring,
        realtime=True,
        speed=SPEED,
        transcript=False,
        log=log,
        operator_console=console,
    )
    with SessionThread(cfg) as run:
        page = open_page(chromium, run.url)  # the first talk starts once the page is open
        expect(page.locator("body")).to_have_attribute("data-conn", "ok")
        page.fill("#operator-name", "wizard")
        page.click("#take-control")
        expect(page.locator("#control-status")).to_have_text("You have control")
        # decisions arrive: candidates with expected score and predicted reaction, the step highlighted
        wait_js(page, "document.querySelectorAll('#history li').length >= 1")
        expect(page.locator("#candidates-body tr")).to_have_count(14)
        # the score column says whose scale it is (this module publishes no meaning of its own)
        expect(page.locator("#score-head")).to_have_text("score")
        expect(page.locator("#score-head")).to_have_attribute(
            "title", "the scoring-test module's own score of each candidate (higher is preferred)"
        )
        expect(page.locator(".node.current")).to_have_count(1)
        expect(page.locator("#activity-name")).to_have_text("job_interview")
        # a bad action parameter: a clear error on the page, nothing reaches the robot
        page.select_option("#action-name", "look_at")
        page.fill("#param-yaw", "5")
        page.fill("#param-pitch", "0")
        page.click("#action-form button[type=submit]")
        expect(page.locator("#toast")).to_have_class("toast err")
        expect(page.locator("#toast")).to_have_text(
            "action 'look_at': parameter 'yaw': 5 is greater than the maximum of 2.1"
        )
        screenshot(page, "action-error.png", "#panel-controls")
        # switch to confirm: the next proposal waits for the operator, who replaces it
        page.click('#autonomy button[data-level="confirm"]')
        expect(page.locator("#autonomy-badge")).to_have_text("confirm")
        expect(page.locator("#pending")).to_be_visible()
        expect(page.locator("#pending-left")).to_contain_text("s left")
        proposed = page.locator("#candidates-body tr.proposed").get_attribute("data-action")
        replacement = page.locator("#candidates-body tr").last.get_attribute("data-action")
        assert proposed and replacement and proposed != replacement
        screenshot(page, "confirm.png")
        page.click(f'#candidates-body tr[data-action="{replacement}"] button')
        expect(page.locator("#toast")).to_contain_text(f"replaced: {replacement}")
        expect(page.locator("#history li").first).to_contain_text(f"{proposed} → {replacement}")
        line = f"wizard#1 replaced {proposed} with {replacement}"
        expect(page.locator("#transcript")).to_contain_text(line)
        page.fill("#say-text", "You are doing great.")
        page.press("#say-text", "Enter")
        expect(page.locator("#transcript")).to_contain_text("says “You are doing great.”")
        screenshot(page, "replaced.png")
        # back to auto: the run goes on by itself to the end
        page.click('#autonomy button[data-level="auto"]')
        result = run.result.result(timeout=4 * DEADLINE_S)
        assert result.ok and len(result.talks[0].decisions) == 12
        # the page survives the end of the run and of the server: the final state stays
        expect(page.locator("#conn")).to_have_text("run ended")
        expect(page.locator("#banner")).to_contain_text("The run ended")
        expect(page.locator("#history li")).to_have_count(12)
        expect(page.locator("#talk-info")).to_contain_text("completed")
        screenshot(page, "live.png")
        assert not page.errors, page.errors
    messages = read_log(log)
    events = [m.event for m in messages]
    verdicts = [e for e in events if isinstance(e, OperatorDecision)]
    [replaced] = [v for v in verdicts if v.verdict == "replaced"]
    assert (replaced.proposed, replaced.action, replaced.operator, replaced.autonomy) == (
        proposed,
        replacement,
        "wizard#1",
        "confirm",
    )
    assert [v.verdict for v in verdicts].count("auto") == 11
    i = next(i for i, e in enumerate(events) if e is replaced)
    made = next(e for e in reversed(events[:i]) if isinstance(e, DecisionMade))
    taken = next(e for e in events[i:] if isinstance(e, ActionExecuted) and e.adaptive)
    fed = next(e for e in events[i:] if isinstance(e, FeedbackScored))
    assert made.action == proposed  # the module's proposal; the operator's action was taken and scored
    assert taken.name == fed.action == replacement
    commands = [e.command for e in events if isinstance(e, OperatorCommand)]
    assert commands == ["take_control", "autonomy", "say", "autonomy"]
    assert any(isinstance(e, RobotSpeechStarted) and e.text == "You are doing great." for e in events)
    assert not any(
        isinstance(e, ActionExecuted) and e.name == "look_at" or isinstance(e, HeadMoved) and e.yaw == 5
        for e in events
    )


class Served:
    """``hri console LOG`` in a subprocess; ``url`` is the address it printed."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "framework.cli.main", "console", *args],
            cwd=REPO_ROOT,
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stderr is not None
        banner = self.proc.stderr.readline()  # the first line, or '' if it died
        found = re.search(r"operator console: (http://\S+)", banner)
        if found is None:
            self.proc.kill()
            rest = self.proc.communicate(timeout=DEADLINE_S)
            raise AssertionError(f"hri console printed {banner!r}{rest}")
        self.url = found.group(1)
        self.banner = banner

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(DEADLINE_S)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()


def test_off_loopback_the_page_needs_the_token(chromium: Any, two_talks: Path) -> None:
    from playwright.sync_api import expect

    served = Served(str(two_talks), "--bind", "127.0.0.2:0")  # not 127.0.0.1: a token is required
    try:
        assert "the token is in the address; it is printed only this once" in served.banner
        url, token = served.url.split("?token=")
        page = open_page(chromium, url)
        expect(page.locator("h1")).to_contain_text("Token required")
        screenshot(page, "token-required.png", "body")
        wrong = page.goto(url + "?token=not-the-right-token-at-all")
        assert wrong is not None and wrong.status == 403
        page.fill("input[name=token]", token)  # the refusal page takes the token
        page.click("button[type=submit]")
        page.wait_for_url(url)  # the token left the address bar: it is in a cookie now
        expect(page.locator("body")).to_have_attribute("data-ready", "1")
        page.context.clear_cookies()  # the next connection is refused, and the page says so
        page.evaluate("window.__console.ws.close()")
        expect(page.locator("body")).to_have_attribute("data-auth", "401")
        expect(page.locator("#banner")).to_contain_text("Not authorized: a token is required")
        assert not page.errors, page.errors
    finally:
        assert served.stop() == 0


def test_a_recorded_run_replayed_with_the_time_slider(chromium: Any, two_talks: Path) -> None:
    from playwright.sync_api import expect

    messages = read_log(two_talks)
    decisions = [m.time for m in messages if isinstance(m.event, DecisionMade)]
    start, end = messages[0].time, messages[-1].time
    served = Served(str(two_talks), "--bind", "127.0.0.1:0")
    try:
        page = open_page(chromium, served.url)
        expect(page.locator("body")).to_have_attribute("data-ready", "1")
        expect(page.locator("#replay-bar")).to_be_visible()
        expect(page.locator("#panel-controls")).to_be_hidden()
        expect(page.locator("#talk-info")).to_contain_text("talk 2 / 2")
        expect(page.locator("#history li")).to_have_count(24)
        expect(page.locator("#adaptations .adaptation")).to_have_count(2)
        expect(page.locator("#replay-marks .mark-adaptation")).to_have_count(2)
        page.locator("#replay-slider").fill("300")
        target = start + (end - start) * 0.3
        wait_js(page, f"Math.abs(Number(document.body.dataset.replayT) - {target}) < 0.5")
        expect(page.locator("#talk-info")).to_contain_text("talk 1 / 2")
        expect(page.locator("#history li")).to_have_count(sum(t <= target for t in decisions))
        page.click("#replay-next")
        nxt = next(t for t in decisions if t > target)
        wait_js(page, f"Math.abs(Number(document.body.dataset.replayT) - {nxt}) < 1e-3")
        expect(page.locator("#history li")).to_have_count(sum(t <= nxt for t in decisions))
        expect(page.locator("#candidates-body tr")).to_have_count(14)
        screenshot(page, "replay.png")
        page.click("#replay-play")
        wait_js(page, f"Number(document.body.dataset.replayT) > {nxt + 5}")
        page.click("#replay-play")
        assert not page.errors, page.errors
    finally:
        assert served.stop() == 0

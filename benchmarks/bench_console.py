"""The operator console's cost to a run, with one headless Chromium (Debian's) connected.

* ``console_interview_wall_s`` - ``interview_wall_s`` (bench_core: the job interview in virtual
  time with the random module, the JSON Lines log written, no transcript) with the console
  attached and one browser watching (a watch-only console on the virtual clock: snapshots at
  most every 0.25 s); the wall seconds of the whole run, less the wait for the browser to open
  the page. ``console_interview_wall_s_without`` is the same run without the console, measured
  in this run (medians of several runs, interleaved so both see the same machine load), and
  ``console_interview_overhead_x`` their ratio. Target: at most 3 (a watched interview still
  takes well under a second; on a 2-core machine most of the difference is Chromium drawing
  the page on the same cores, so it moves with the machine's load).
* ``console_interview_host_cpu_x`` - the same ratio for the CPU time of the run's own thread
  (the console's work in the run: folding every event into the page's state, the snapshots,
  the web server). Target: at most 2.
* ``console_event_to_page_ms_p50`` / ``_p95`` / ``_max`` - real time: the interview runs on the
  wall clock (10 times faster than real time, as background traffic) and a probe ``LogMessage``
  is published on its bus every 50 ms; the page stamps the moment the probe's transcript line
  is in its DOM (a MutationObserver). Same machine, same clock: the latency is page stamp minus
  publish stamp. ``console_event_to_frame_ms_p95``: until the next animation frame after it
  (about when it is painted). Target: p95 at most 100 ms (what a person notices).
* ``console_frames_dropped`` - frames the browser did not get one by one in the real-time run.
  Target: 0.

Needs Chromium (``apt-get install chromium``) and the test extra (playwright); it fails with a
clear message without them.
"""

from __future__ import annotations

import asyncio
import shutil
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
INTERVIEW = ROOT / "activity_scripts" / "job_interview.yaml"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
OVERHEAD_TARGET_X = 3.0
HOST_CPU_TARGET_X = 2.0
LATENCY_TARGET_MS = 100.0
DEADLINE_MS = 120_000
PROBE_JS = """() => {
  window.__probes = {};
  new MutationObserver((records) => {
    const now = performance.timeOrigin + performance.now();
    for (const r of records) for (const n of r.addedNodes) {
      const m = /latency-probe-(\\d+)/.exec(n.textContent || "");
      if (m && !(m[1] in window.__probes)) {
        const entry = window.__probes[m[1]] = {dom: now, frame: null};
        requestAnimationFrame(() => { entry.frame = performance.timeOrigin + performance.now(); });
      }
    }
  }).observe(document.getElementById("transcript"), {childList: true});
  return true;
}"""


class _Run:
    """A session in a background thread (playwright's loop runs in this one); ``wall`` is the
    wall time of the whole run (script loading included, as bench_core measures it)."""

    def __init__(self, cfg: Any) -> None:
        from framework.app.session import Session

        self.session = Session(cfg)
        self.result: Any = None
        self.wall = self.cpu = 0.0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        end = time.monotonic() + 60
        while cfg.operator_console is not None and (self.console is None or self.console.loop is None):
            if time.monotonic() > end or not self.thread.is_alive():
                raise RuntimeError("the console did not start")
            time.sleep(0.01)

    def _run(self) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        self.result = self.session.run()
        self.wall, self.cpu = time.perf_counter() - t0, time.thread_time() - c0

    @property
    def console(self) -> Any:
        return self.session.operator_console


def _page(browser: Any, url: str) -> Any:
    page = browser.new_page(viewport={"width": 1600, "height": 1000})
    page.goto(url)
    # the first snapshot arrived (it stays so: a virtual-clock run may be over before a check for
    # "connected" runs, and the page then says "run ended")
    page.wait_for_function("() => document.body.dataset.ready === '1'", timeout=DEADLINE_MS)
    return page


def interview_wall_s(browser: Any | None, log_dir: Path, i: int) -> tuple[float, float]:
    """One virtual-clock interview; with ``browser``, the console attached and one page open.
    ``(wall seconds, CPU seconds of the run's thread)``."""
    from framework.app.session import SessionConfig
    from framework.runtime.console.config import ConsoleConfig

    console = ConsoleConfig(port=0, wait_for_viewer=True) if browser is not None else None
    run = _Run(
        SessionConfig(
            script=INTERVIEW,
            seed=i,
            decision="random",
            transcript=False,
            log=log_dir / f"run{i}.jsonl",
            operator_console=console,
        )
    )
    wall = run.wall
    if browser is not None:
        page = _page(browser, run.console.url)
        run.thread.join(120)
        wall = run.wall - run.console.waited_s
        page.wait_for_function(
            "() => window.__console.control && window.__console.control.ended", timeout=DEADLINE_MS
        )
        page.close()
    run.thread.join(120)
    if run.result is None or not run.result.ok:
        raise RuntimeError(f"interview run {i} did not complete")
    return (wall if browser is not None else run.wall), run.cpu


def latency(browser: Any, probes: int) -> dict[str, float]:
    """Event-to-page latency of ``probes`` LogMessages among a real-time interview's traffic."""
    from framework.app.session import SessionConfig
    from framework.core.events import LogMessage
    from framework.runtime.console.config import ConsoleConfig

    cfg = SessionConfig(
        script=INTERVIEW,
        seed=0,
        decision="random",
        transcript=False,
        realtime=True,
        speed=10.0,
        operator_console=ConsoleConfig(port=0, wait_for_viewer=True),
    )
    run = _Run(cfg)
    console = run.console
    page = _page(browser, console.url)
    page.evaluate(PROBE_JS)
    sent: dict[int, float] = {}

    async def probe() -> None:
        for k in range(probes):
            sent[k] = time.time() * 1000.0
            console.bus.publish_nowait(LogMessage(message=f"latency-probe-{k}"))
            await asyncio.sleep(0.05)

    asyncio.run_coroutine_threadsafe(probe(), console.loop).result(120)
    page.wait_for_function(
        f"() => Object.values(window.__probes).filter((p) => p.frame).length >= {probes}", timeout=DEADLINE_MS
    )
    seen: dict[str, dict[str, float]] = page.evaluate("() => window.__probes")
    dropped = sum(c["dropped"] for c in console.stats()["clients"].values())
    run.session.request_stop()  # as Ctrl-C: the run stops cleanly
    run.thread.join(120)
    page.close()
    dom = sorted(seen[str(k)]["dom"] - sent[k] for k in range(probes))
    frame = sorted(seen[str(k)]["frame"] - sent[k] for k in range(probes))

    def q(xs: list[float], p: float) -> float:
        return xs[min(len(xs) - 1, int(round(p * (len(xs) - 1))))]

    return {
        "console_event_to_page_ms_p50": round(q(dom, 0.5), 2),
        "console_event_to_page_ms_p95": round(q(dom, 0.95), 2),
        "console_event_to_page_ms_p95_target": LATENCY_TARGET_MS,
        "console_event_to_page_ms_p95_target_met": float(q(dom, 0.95) <= LATENCY_TARGET_MS),
        "console_event_to_page_ms_max": round(dom[-1], 2),
        "console_event_to_frame_ms_p95": round(q(frame, 0.95), 2),
        "console_latency_probes": float(probes),
        "console_frames_dropped": float(dropped),
        "console_frames_dropped_target": 0.0,
        "console_frames_dropped_target_met": float(dropped == 0),
    }


def run(quick: bool = False) -> dict[str, float]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise RuntimeError("the console benchmark needs playwright (pip install -e '.[test]')") from None
    if not Path(CHROMIUM).exists():
        raise RuntimeError("the console benchmark needs Debian's chromium (apt-get install chromium)")
    runs = 3 if quick else 7
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            interview_wall_s(None, Path(tmp), 0)  # warm up imports and caches
            interview_wall_s(browser, Path(tmp), 0)
            without, with_console = [], []
            for i in range(1, runs + 1):  # interleaved: both see the same machine load
                without.append(interview_wall_s(None, Path(tmp), i))
                with_console.append(interview_wall_s(browser, Path(tmp), i))
            base, wall = (statistics.median(w for w, _ in runs_) for runs_ in (without, with_console))
            cpu_x = statistics.median(c for _, c in with_console) / statistics.median(c for _, c in without)
            out.update(
                {
                    "console_interview_wall_s": round(wall, 4),
                    "console_interview_wall_s_without": round(base, 4),
                    "console_interview_overhead_x": round(wall / base, 3),
                    "console_interview_overhead_x_target": OVERHEAD_TARGET_X,
                    "console_interview_overhead_x_target_met": float(wall / base <= OVERHEAD_TARGET_X),
                    "console_interview_host_cpu_x": round(cpu_x, 3),
                    "console_interview_host_cpu_x_target": HOST_CPU_TARGET_X,
                    "console_interview_host_cpu_x_target_met": float(cpu_x <= HOST_CPU_TARGET_X),
                }
            )
            out.update(latency(browser, 60 if quick else 200))
        finally:
            browser.close()
    return out


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))

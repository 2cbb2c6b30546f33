"""Distribution and perception benchmark.

* ``mqtt_roundtrip_ms_median`` / ``mqtt_roundtrip_ms_p99`` - one decision request and its reply
  through a real Mosquitto on loopback: :class:`~framework.decision.remote.RemoteDecision` in
  this process, ``hri serve decision`` (MPC, LightGBM, H=1) in another, talking only through the
  broker. Target: median <= 5 ms.
* ``inprocess_roundtrip_ms_median`` / ``_p99`` - the same requests, the same model and protocol,
  with the service on the same in-process bus (no broker, no network): what MQTT adds is the
  difference.
* ``flood_quiet_roundtrip_ms_p99`` / ``flood_roundtrip_ms_p99`` (and ``_median``) - the same
  MQTT decisions of a well-behaved client, side by side in one run: without and then while
  another client (``tests/support/flood.py``, its own process and connection) floods the service with
  2,000 decide requests/s; ``flood_fallbacks`` counts the well-behaved client's decisions that
  fell back (the issue-11 finding: 7 of 12), ``flood_served`` the flooder's requests the service
  applied and ``flood_dropped`` those it dropped at the flooder's own queues.
* ``perception_fps`` - 640 x 480 frames through the camera pipeline (face detection, tracking,
  gaze and position at 10 Hz) on one core (``cv2.setNumThreads(1)``), frames already decoded as a
  camera delivers them; the clip shows a person for 70 % of the frames. Target >= 30.
  ``perception_fps_no_face`` is the same on frames without a person (the detector then searches
  the whole frame), ``perception_fps_with_decode`` includes reading the MJPEG file.

The model: the cached default LightGBM model (the paper's 500 trees, 3000 simulated talks) if
it exists, otherwise LightGBM with the paper's hyper-parameters (500 trees) trained on a small
generated dataset (``lgbm_trees`` and ``model_training_sims`` say which). Decision contexts are
the "before" parts of simulated rounds. If Mosquitto is not installed, the MQTT figures are
missing and ``mqtt_available`` is 0.
"""

from __future__ import annotations

import asyncio
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
ROUNDTRIP_TARGET_MS = 5.0
FPS_TARGET = 30.0


def _model(tmp: Path, quick: bool) -> tuple[Path, dict[str, float]]:
    from framework.app.bootstrap import default_model_path
    from framework.learning.user_models import make_user_model, read_header, save_model

    cached = default_model_path()
    if cached.is_file():
        try:
            header = read_header(cached)
            return cached, {
                "lgbm_trees": 500.0,
                "model_training_sims": float(header.get("n_sims", 3000) or 3000),
            }
        except Exception:  # noqa: BLE001 - fall back to training a small one
            pass
    from simulator.batch.datasets import generate_dataset

    sims = 40 if quick else 150
    ds = generate_dataset(sims, seed=0, workers=1)
    model = make_user_model("lgbm")  # the paper's hyper-parameters (500 trees)
    model.fit(ds.model_inputs(), ds.y)
    path = save_model(model, tmp / "bench.hrimodel", {"rows": len(ds.y), "n_sims": sims})
    return path, {"lgbm_trees": float(model.n_estimators), "model_training_sims": float(sims)}


def _contexts(n: int) -> list[Any]:
    """The "before" parts of simulated rounds (talkative persona, random actions), seeded."""
    import random

    from framework.decision.module import Decision, DecisionContext
    from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
    from simulator.batch.talk import simulate_talk
    from simulator.user.persona_user import create_user

    out: list[Any] = []
    rng = random.Random(0)
    seed = 0
    while len(out) < n:
        samples = simulate_talk(
            create_user("talkative", None, seed), lambda ctx: Decision(rng.choice(ADAPTIVE_ACTIONS)), talk=0
        )
        out += [DecisionContext(s.before, s.robot_before, round=s.round) for s in samples]
        seed += 1
    return out[:n]


def _stats(ms: list[float]) -> tuple[float, float]:
    ms = sorted(ms)
    p99 = ms[min(len(ms) - 1, int(round(0.99 * (len(ms) - 1))))]
    return statistics.median(ms), p99


async def _measure(rd: Any, contexts: list[Any], warmup: int) -> list[float]:
    for ctx in contexts[:warmup]:
        await rd.decide(ctx)
    times: list[float] = []
    for ctx in contexts:
        t0 = time.perf_counter()
        d = await rd.decide(ctx)
        times.append((time.perf_counter() - t0) * 1000)
        if d.reason.startswith("fallback"):
            raise RuntimeError(f"the decision service did not answer: {d.reason}")
    return times


def roundtrips(model: Path, contexts: list[Any]) -> dict[str, float]:
    sys.path.insert(0, str(ROOT))  # the test suite's broker helper: tests.support.mosquitto
    from framework.core.bus import EventBus
    from framework.core.clock import WallClock
    from framework.decision.remote import RemoteDecision
    from framework.decision.service import DecisionService
    from framework.mqtt.transport import MqttTransport
    from tests.support.mosquitto import Broker, mosquitto_binary

    figures: dict[str, float] = {}
    # In-process: the service on the same bus, same model and protocol.
    clock = WallClock()

    async def inprocess() -> list[float]:
        bus = EventBus(clock)
        svc = DecisionService(bus, model=model)
        await svc.start()
        await bus.start()
        rd = RemoteDecision(bus, client_id="bench", deadline_s=10.0)
        await rd.setup()
        try:
            return await _measure(rd, contexts, 20)
        finally:
            await svc.stop()
            await bus.stop()

    med, p99 = _stats(clock.run(inprocess()))
    figures["inprocess_roundtrip_ms_median"], figures["inprocess_roundtrip_ms_p99"] = med, p99
    if mosquitto_binary() is None:
        figures["mqtt_available"] = 0.0
        return figures
    figures["mqtt_available"] = 1.0
    with tempfile.TemporaryDirectory(prefix="hri-bench-mqtt-") as tmp:
        broker = Broker(Path(tmp) / "broker")
        broker.start()
        service = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "framework.cli.main",
                "serve",
                "decision",
                "--broker",
                broker.url,
                "--model",
                str(model),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        try:
            assert service.stdout is not None
            line = service.stdout.readline()
            if "ready" not in line:
                err = service.stderr.read() if service.stderr else ""
                raise RuntimeError(f"decision service did not start: {line} {err}")

            async def remote() -> list[float]:
                bus = EventBus(WallClock(), MqttTransport(broker.url))
                await bus.start()
                rd = RemoteDecision(bus, client_id="bench", deadline_s=10.0)
                await rd.setup()
                await asyncio.sleep(0.2)
                try:
                    return await _measure(rd, contexts, 20)
                finally:
                    await bus.stop()

            med, p99 = _stats(WallClock().run(remote()))
            figures.update(_under_flood(broker.url, contexts[:60]))
        finally:
            service.terminate()
            out, _ = service.communicate(timeout=30)
            broker.stop()
        try:
            served = json.loads(out.strip().splitlines()[-1])
            figures["flood_served"] = float(served["per_client"].get("flooder", {}).get("decided", 0))
            figures["flood_dropped"] = float(served["overloaded"] + served["transport"]["dropped_incoming"])
        except (ValueError, IndexError, KeyError):
            pass
    figures["mqtt_roundtrip_ms_median"], figures["mqtt_roundtrip_ms_p99"] = med, p99
    figures["mqtt_roundtrip_ms_median_target"] = ROUNDTRIP_TARGET_MS
    figures["mqtt_roundtrip_ms_median_target_met"] = float(med <= ROUNDTRIP_TARGET_MS)
    figures["mqtt_overhead_ms_median"] = med - figures["inprocess_roundtrip_ms_median"]
    return figures


FLOOD_RATE = 2000  # requests/s, as in the issue


def _under_flood(url: str, contexts: list[Any]) -> dict[str, float]:
    """The p99 of a well-behaved client (one decision every 50 ms, a robot's pace is far slower)
    without a flood, then while ``tests/support/flood.py`` floods the service; bounded in count."""
    from framework.core.bus import EventBus
    from framework.core.clock import WallClock
    from framework.decision.remote import RemoteDecision
    from framework.mqtt.transport import MqttTransport

    async def paced(rd: Any) -> tuple[list[float], int]:
        times, fallbacks = [], 0
        for ctx in contexts:
            t0 = time.perf_counter()
            d = await rd.decide(ctx)
            times.append((time.perf_counter() - t0) * 1000)
            fallbacks += d.reason.startswith("fallback")
            await asyncio.sleep(0.05)
        return times, fallbacks

    async def main() -> dict[str, float]:
        bus = EventBus(WallClock(), MqttTransport(url))
        await bus.start()
        rd = RemoteDecision(bus, client_id="polite", deadline_s=2.0)
        await rd.setup()
        await asyncio.sleep(0.2)
        out: dict[str, float] = {}
        try:
            quiet, _ = await paced(rd)
            # Enough requests to outlast the measurement (~60 decisions every 50 ms, plus slack).
            count = int(FLOOD_RATE * (len(contexts) * 0.06 + 3))
            flood = await asyncio.create_subprocess_exec(
                sys.executable,
                str(ROOT / "tests" / "support" / "flood.py"),
                url,
                "flooder",
                str(FLOOD_RATE),
                str(count),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            await asyncio.sleep(1.0)  # the flood is on
            loud, fallbacks = await paced(rd)
            if flood.returncode is None:
                flood.kill()
            await flood.wait()
        finally:
            await bus.stop()
        out["flood_quiet_roundtrip_ms_median"], out["flood_quiet_roundtrip_ms_p99"] = _stats(quiet)
        out["flood_roundtrip_ms_median"], out["flood_roundtrip_ms_p99"] = _stats(loud)
        out["flood_fallbacks"] = float(fallbacks)
        out["flood_rate"] = float(FLOOD_RATE)
        return out

    result: dict[str, float] = WallClock().run(main())
    return result


def perception(quick: bool) -> dict[str, float]:
    import cv2

    from framework.perception.camera import Frame, VideoFileSource
    from framework.perception.pipeline import PerceptionPipeline
    from framework.perception.sample_video import Shot, frame_of, write_video

    cv2.setNumThreads(1)
    reps = 1 if quick else 3
    shots = [Shot(60, x=0.3, x_end=0.7), Shot(60, photo="coffee"), Shot(80, x=0.5, x_end=0.35)]
    frames: list[Frame] = []
    cache: dict[str, Any] = {}
    for shot in shots:
        for i in range(shot.frames):
            frames.append(Frame(len(frames), len(frames) / 30.0, frame_of(shot, i, cache)))
    face_share = 140 / 200

    def fps(fs: list[Frame]) -> float:
        best = 0.0
        for _ in range(reps):
            pipe = PerceptionPipeline(None, rate_hz=10)
            t0 = time.perf_counter()
            for f in fs:
                pipe.process(f)
            best = max(best, len(fs) / (time.perf_counter() - t0))
        return best

    figures = {"perception_fps": fps(frames), "perception_face_share": face_share}
    empty = [
        Frame(i, i / 30.0, frame_of(Shot(1, photo=p), 0, cache))
        for i, p in enumerate(["coffee", "rocket", "chelsea", "coffee"] * 15)
    ]
    figures["perception_fps_no_face"] = fps(empty)
    with tempfile.TemporaryDirectory(prefix="hri-bench-video-") as tmp:
        path = write_video(Path(tmp) / "clip.avi", shots)
        pipe = PerceptionPipeline(None, rate_hz=10)
        t0 = time.perf_counter()
        n = 0
        with VideoFileSource(path) as src:
            for f in src:
                pipe.process(f)
                n += 1
        figures["perception_fps_with_decode"] = n / (time.perf_counter() - t0)
    figures["perception_fps_target"] = FPS_TARGET
    figures["perception_fps_target_met"] = float(figures["perception_fps"] >= FPS_TARGET)
    return figures


def run(quick: bool = False) -> dict[str, float]:
    figures: dict[str, float] = {"quick": float(quick)}
    with tempfile.TemporaryDirectory(prefix="hri-bench-model-") as tmp:
        model, info = _model(Path(tmp), quick)
        figures.update(info)
        contexts = _contexts(100 if quick else 500)
        figures["roundtrip_requests"] = float(len(contexts))
        figures.update(roundtrips(model, contexts))
    figures.update(perception(quick))
    return figures


if __name__ == "__main__":  # pragma: no cover
    import json

    print(json.dumps(run("--quick" in sys.argv), indent=2, sort_keys=True))

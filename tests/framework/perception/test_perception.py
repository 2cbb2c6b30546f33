"""Camera perception on real photographs (scikit-image's samples) composed into short videos."""

from __future__ import annotations

import asyncio
import json
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from framework.core.bus import EventBus
from framework.core.clock import VirtualClock, WallClock
from framework.core.errors import ConfigError
from framework.core.events import (
    EmotionSample,
    Event,
    FaceFound,
    FaceLost,
    FacePosition,
    GazeSample,
    HeadMoved,
)
from framework.interaction.robot import RobotBackend
from framework.perception import gaze
from framework.perception.camera import CameraSource, VideoFileSource, open_source
from framework.perception.face_tracking import YAW_LIMIT, FaceFollower
from framework.perception.faces import FaceBox, FaceDetector, FaceTracker, to_gray
from framework.perception.interfaces import (
    EMOTION_RECOGNIZERS,
    EmotionEstimate,
    EmotionRecognizer,
    QuestionDetector,
    make_emotion_recognizer,
    register_emotion_recognizer,
)
from framework.perception.pipeline import PerceptionPipeline
from framework.perception.sample_video import Shot, frame_of, write_video
from tests.support.mosquitto import Broker
from tests.support.paths import HRI, REPO_ROOT

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def videos(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("videos")
    return {
        # A person moves left to right, leaves (other photographs), and comes back at the centre.
        "person": write_video(
            d / "person.avi", [Shot(40, x=0.3, x_end=0.7), Shot(30, photo="coffee"), Shot(30, x=0.5)]
        ),
        "empty": write_video(
            d / "empty.avi", [Shot(20, photo="coffee"), Shot(20, photo="rocket"), Shot(20, photo="chelsea")]
        ),
        "left": write_video(d / "left.avi", [Shot(30, x=0.2, scale=0.7)]),
    }


def run_pipeline(path: Path, **kwargs: Any) -> tuple[list[Event], PerceptionPipeline]:
    clock = VirtualClock()
    events: list[Event] = []

    async def main() -> PerceptionPipeline:
        bus = EventBus(clock)
        await bus.start()
        sub = bus.subscribe("#", maxsize=100_000)
        follow = kwargs.pop("follow", False)
        follower = FaceFollower(bus) if follow else None
        if follower:
            follower.start()
        pipe = PerceptionPipeline(bus, **kwargs)
        with VideoFileSource(path) as src:
            await pipe.run(src)
        await asyncio.sleep(0)
        await bus.stop()
        events.extend(m.event for m in iter(sub.get_nowait, None))
        return pipe

    pipe = clock.run(main())
    return events, pipe


# --------------------------------------------------------------------------- pipeline on videos
def test_face_found_lost_positions_and_gaze(videos: dict[str, Path]) -> None:
    events, pipe = run_pipeline(videos["person"], rate_hz=10)
    changes = [(type(e).__name__, e.face_id) for e in events if isinstance(e, FaceFound | FaceLost)]
    assert changes == [("FaceFound", 1), ("FaceLost", 1), ("FaceFound", 2), ("FaceLost", 2)]
    positions = [e for e in events if isinstance(e, FacePosition)]
    first = [p for p in positions if p.face_id == 1]
    second = [p for p in positions if p.face_id == 2]
    # 40 + 30 frames at 30 fps with the face, 10 samples per second (minus the hysteresis frames).
    assert 9 <= len(first) <= 14 and 7 <= len(second) <= 11
    xs = [p.x for p in first]
    assert xs[0] < 0.4 and xs[-1] > 0.55 and all(b >= a - 0.01 for a, b in zip(xs, xs[1:], strict=False))
    assert all(abs(p.x - 0.47) < 0.06 for p in second)  # the face sits just left of the photo's centre
    assert all(0.1 < p.y < 0.35 and 0.08 < p.width < 0.25 for p in positions)
    gazes = [e.direction for e in events if isinstance(e, GazeSample)]
    assert len(gazes) == len(positions)
    assert gazes.count("contact") / len(gazes) >= 0.9  # a frontal portrait looks at the camera
    assert all(e.source == "camera" for e in events if isinstance(e, FacePosition | GazeSample | FaceFound))
    assert pipe.stats.frames == 100


def test_no_face_video_gives_no_face_events(videos: dict[str, Path]) -> None:
    events, pipe = run_pipeline(videos["empty"])
    assert not [e for e in events if isinstance(e, FaceFound | FaceLost | FacePosition | GazeSample)]
    assert pipe.stats.frames == 60 and pipe.stats.faces_found == 0


def test_rate_controls_the_samples(videos: dict[str, Path]) -> None:
    slow, _ = run_pipeline(videos["left"], rate_hz=2)
    fast, _ = run_pipeline(videos["left"], rate_hz=30)
    n_slow = sum(isinstance(e, FacePosition) for e in slow)
    n_fast = sum(isinstance(e, FacePosition) for e in fast)
    assert 1 <= n_slow <= 3 and n_fast >= 25


def test_tracker_turns_the_head_towards_the_face(videos: dict[str, Path]) -> None:
    events, _ = run_pipeline(videos["left"], follow=True)
    moves = [e for e in events if isinstance(e, HeadMoved)]
    assert moves, "the head never moved"
    yaws = [m.yaw for m in moves]
    # The face is on the image's left: the head turns left (positive yaw), step by step, within limits.
    assert yaws == sorted(yaws) and yaws[0] > 0 and yaws[-1] <= YAW_LIMIT
    assert all(b - a <= 0.25 + 1e-9 for a, b in zip(yaws, yaws[1:], strict=False))


def test_face_follower_calls_the_robot_backend() -> None:
    class Head(RobotBackend):
        def __init__(self) -> None:
            super().__init__()
            self.calls: list[tuple[float, float]] = []

        async def say(self, text: str, *, question: bool = False) -> float:
            return 0.0

        async def gesture(self, name: str) -> None:
            return None

        async def look_at(self, yaw: float, pitch: float) -> None:
            self.calls.append((yaw, pitch))

    clock = VirtualClock()
    robot = Head()

    async def main() -> None:
        bus = EventBus(clock)
        await bus.start()
        f = FaceFollower(bus, robot, gain=0.5, dead_zone=0.05)
        f.start()
        for x, y in ((0.5, 0.5), (0.52, 0.49), (0.9, 0.5), (0.9, 0.5), (0.5, 0.8)):
            await bus.publish(FacePosition(source="camera", x=x, y=y))
            await clock.sleep(0.01)
        f.stop()
        await bus.stop()

    clock.run(main())
    assert len(robot.calls) == 3  # the two centred positions are inside the dead zone
    (y1, p1), (y2, _), (y3, p3) = robot.calls
    assert y1 < 0 and y2 < y1 and p1 == 0.0  # face on the right: turn right (negative yaw)
    assert y3 == y2 and p3 > 0  # face low: tilt down


# --------------------------------------------------------------------------- detector, tracker, gaze
def test_detector_finds_the_astronaut_and_nothing_in_other_photos() -> None:
    det = FaceDetector()
    face = det.detect(to_gray(frame_of(Shot(1, x=0.5), 0)))
    assert len(face) == 1
    (cx, cy), w = face[0].center, face[0].w
    assert 260 < cx < 340 and 60 < cy < 140 and 60 < w < 120
    near = det.detect_near(to_gray(frame_of(Shot(1, x=0.52), 0)), face[0])
    assert len(near) == 1 and near[0].center[0] > cx
    for photo in ("coffee", "rocket", "chelsea"):
        assert det.detect(to_gray(frame_of(Shot(1, photo=photo), 0))) == []


def test_tracker_hysteresis() -> None:
    t = FaceTracker(found_after=3, lost_after=4)
    box = FaceBox(100, 100, 80, 80)
    # One spurious detection does not make a face.
    assert not t.update([box], 0).found
    assert not t.update([], 1).found
    assert not t.update([], 2).visible
    # Three in a row do; small movement keeps the same face.
    ups = [t.update([FaceBox(100 + 3 * i, 100, 80, 80)], 3 + i) for i in range(3)]
    assert [len(u.found) for u in ups] == [0, 0, 1] and ups[2].found[0].face_id == 1
    # Up to three missed frames are tolerated; the fourth loses it.
    misses = [t.update([], 10 + i) for i in range(4)]
    assert [len(u.lost) for u in misses] == [0, 0, 0, 1]
    assert [bool(u.visible) for u in misses] == [True, True, True, False]
    # The next face is a new one.
    for i in range(3):
        u = t.update([box], 20 + i)
    assert u.found and u.found[0].face_id == 2


def test_gaze_heuristic_classes() -> None:
    face = FaceBox(200, 100, 120, 120)  # centre (260, 160), eyes normally at y = 100 + 0.38 * 120

    def eyes(dx: float, dy: float) -> list[FaceBox]:
        y = 100 + 0.38 * 120 - 10 + dy
        return [FaceBox(225 + dx, y, 20, 20), FaceBox(275 + dx, y, 20, 20)]

    size = (640, 480)
    cases = {
        (0, 0): "contact",
        (25, 0): "right",
        (-25, 0): "left",
        (0, 25): "down",
        (0, -25): "up",
        (25, 25): "diagonal",
        (3, -2): "contact",
    }
    for (dx, dy), want in cases.items():
        assert gaze.classify(gaze.estimate(face, eyes(dx, dy), size)) == want, (dx, dy)
    # Without eyes, a face at the image border looks past the camera.
    assert gaze.classify(gaze.estimate(FaceBox(0, 200, 60, 60), [], size)) == "left"
    assert gaze.classify(gaze.estimate(FaceBox(590, 200, 60, 60), [], size)) == "right"
    assert gaze.classify(gaze.estimate(FaceBox(590, 0, 60, 40), [], size)) == "diagonal"
    assert gaze.classify(gaze.estimate(FaceBox(300, 200, 60, 60), [], size)) == "contact"
    d = gaze.estimate(face, eyes(0, 0), size)
    assert d.source == "eyes" and abs(d.yaw) < 0.2 and abs(d.pitch) < 0.2


# --------------------------------------------------------------------------- sources and plugins
def test_clear_errors_for_missing_or_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        VideoFileSource(tmp_path / "nope.avi")
    bad = tmp_path / "bad.avi"
    bad.write_text("not a video")
    with pytest.raises(ConfigError, match="cannot read video file"):
        VideoFileSource(bad)
    with pytest.raises(ConfigError, match="camera 7 is not available"):
        CameraSource(7)
    with pytest.raises(ConfigError, match="exactly one"):
        open_source()


@register_emotion_recognizer
class BrightFaceHappy(EmotionRecognizer):
    """Test plug-in: 'happy' for a bright face crop, else 'sad'."""

    name = "test-bright-happy"
    calls = 0

    def recognize(self, face_bgr: np.ndarray) -> EmotionEstimate | None:
        BrightFaceHappy.calls += 1
        assert face_bgr.ndim == 3 and face_bgr.shape[2] == 3
        return EmotionEstimate("happy" if float(face_bgr.mean()) > 60 else "sad", 0.8)


def test_emotion_recognizer_plugin_publishes_samples(videos: dict[str, Path]) -> None:
    assert "test-bright-happy" in EMOTION_RECOGNIZERS and "neutral" in EMOTION_RECOGNIZERS
    events, pipe = run_pipeline(videos["left"], emotion=make_emotion_recognizer("test-bright-happy"))
    samples = [e for e in events if isinstance(e, EmotionSample)]
    positions = [e for e in events if isinstance(e, FacePosition)]
    assert samples and len(samples) == len(positions) == pipe.stats.emotions
    assert {s.emotion for s in samples} == {"happy"} and all(s.confidence == 0.8 for s in samples)
    with pytest.raises(ConfigError, match="unknown emotion recognizer"):
        make_emotion_recognizer("no-such-model")
    with pytest.raises(ValueError, match="not one of"):
        EmotionEstimate("bored")
    assert QuestionDetector.__abstractmethods__ == frozenset({"detect"})


def test_hri_perceive_command(videos: dict[str, Path]) -> None:
    r = subprocess.run(
        [*HRI, "perceive", "--video", str(videos["person"]), "--max-frames", "45", "--rate", "5"],
        capture_output=True,
        text=True,
        timeout=90,
        cwd=REPO_ROOT,
    )
    assert r.returncode == 0, r.stderr
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    types = [x["type"] for x in lines]
    assert types[0] == "FaceFound" and types[-1] == "FaceLost" and "GazeSample" in types
    assert "45 frames" in r.stderr and "1 faces found" in r.stderr
    r = subprocess.run(
        [*HRI, "perceive", "--video", "missing.avi"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO_ROOT,
    )
    assert r.returncode == 2 and r.stderr.strip() == "error: video file missing.avi does not exist"


@pytest.mark.mqtt
def test_perception_events_over_mqtt(videos: dict[str, Path], broker: Broker) -> None:
    from framework.mqtt.transport import MqttTransport

    async def main() -> list[Event]:
        bus = EventBus(WallClock(), MqttTransport(broker.url))
        await bus.start()
        sub = bus.subscribe("perception/camera/#", maxsize=10_000)
        await asyncio.sleep(0.2)
        proc = await asyncio.create_subprocess_exec(
            *HRI,
            "perceive",
            "--video",
            str(videos["left"]),
            "--broker",
            broker.url,
            "-q",
            "--follow",
            cwd=str(REPO_ROOT),
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.PIPE,
        )
        out, err = await proc.communicate()
        assert proc.returncode == 0, err.decode()
        assert "on mqtt://127.0.0.1" in out.decode()
        await asyncio.sleep(0.3)
        got = [m.event for m in iter(sub.get_nowait, None)]
        await bus.stop()
        return got

    got = WallClock().run(main())
    kinds = [type(e).__name__ for e in got]
    assert kinds[0] == "FaceFound" and kinds[-1] == "FaceLost"
    assert kinds.count("FacePosition") == kinds.count("GazeSample") >= 5


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    yield
    cv2.setNumThreads(n)

"""``hri perceive``: camera perception on the bus (face found/lost, position, gaze, emotion).

Reads a video file (``--video``) or a camera (``--camera N``), and publishes the perception
events on an MQTT broker (``--broker``; the robot process sees them as ``perception/camera/...``)
or, without a broker, prints them one per line. ``--follow`` adds the face-tracking component,
which publishes ``HeadMoved`` commands for the robot's head.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
from pathlib import Path
from typing import Any

from framework.cli.options import add_password_file_option, broker_from_args
from framework.core.bus import EventBus
from framework.core.clock import WallClock
from framework.core.errors import ConfigError
from framework.core.events import Message
from framework.core.registry import load_module
from framework.core.signals import on_stop_signal
from framework.core.transport import InProcessTransport, Transport
from framework.perception.face_tracking import FaceFollower
from framework.perception.interfaces import make_emotion_recognizer


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "perceive",
        help="camera perception: publish face, gaze and emotion events",
        description="Detect and track faces in a video file or a camera, estimate head-direction gaze, and "
        "publish FaceFound/FaceLost/FacePosition/GazeSample events at --rate per second, on an "
        "MQTT broker (--broker) or printed to stdout.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--video", type=Path, metavar="FILE", help="video file to read")
    src.add_argument("--camera", type=int, metavar="N", help="camera index (/dev/videoN)")
    p.add_argument(
        "--broker", default=None, metavar="URL", help="publish on this MQTT broker (mqtt://host:port)"
    )
    add_password_file_option(p)
    p.add_argument("--prefix", default="hri", help="MQTT topic prefix (default hri)")
    p.add_argument(
        "--rate",
        type=float,
        default=10.0,
        metavar="HZ",
        help="face position / gaze samples per second (default 10)",
    )
    p.add_argument("--max-frames", type=int, default=None, metavar="N", help="stop after N frames")
    p.add_argument("--source", default="camera", help="source name in the topics (default camera)")
    p.add_argument(
        "--emotion",
        default=None,
        metavar="NAME",
        help="emotion recogniser to run on the face (registered name; none by default)",
    )
    p.add_argument(
        "--follow", action="store_true", help="turn the robot's head to follow the face (HeadMoved)"
    )
    p.add_argument("--robot", default="pepper", help="robot id for --follow (default pepper)")
    p.add_argument("--realtime", action="store_true", help="play a video file at its frame rate")
    p.add_argument(
        "--actions",
        action="append",
        default=[],
        metavar="MODULE",
        help="import a module first (e.g. one registering your emotion recogniser)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="print only the summary")
    p.set_defaults(func=perceive)


def perceive(args: argparse.Namespace) -> int:
    from framework.perception.camera import open_source  # heavy: OpenCV
    from framework.perception.pipeline import PerceptionPipeline  # heavy: OpenCV

    if args.max_frames is not None and args.max_frames < 1:
        raise ConfigError(f"--max-frames must be at least 1 (got {args.max_frames})")
    for module in args.actions:
        load_module(module)
    emotion = make_emotion_recognizer(args.emotion) if args.emotion else None
    transport: Transport = InProcessTransport()
    if args.broker:
        from framework.mqtt.transport import MqttTransport  # optional: aiomqtt, only with a broker

        transport = MqttTransport(
            broker_from_args(args.broker, args.password_file),
            prefix=args.prefix,
            forward_topics=("perception/#", "robot/+/head"),
        )
    pipeline = PerceptionPipeline(source_name=args.source, rate_hz=args.rate, emotion=emotion)
    source = open_source(video=args.video, camera=args.camera)
    clock = WallClock()
    result: dict[str, Any] = {}

    async def main() -> None:
        bus = EventBus(clock, transport, origin="hri-perceive" if not args.broker else "local")
        pipeline.bus = bus
        if not args.quiet:

            def show(message: Message) -> None:
                print(
                    json.dumps(
                        {
                            "t": round(message.time, 3),
                            "type": message.event.type_name(),
                            **message.event.to_dict(),
                        },
                        sort_keys=True,
                    ),
                    flush=True,
                )

            bus.on("perception/#", show, name="print", maxsize=100_000)
            bus.on("robot/+/head", show, name="print-head", maxsize=100_000)
        follower = FaceFollower(bus, robot_id=args.robot, source=args.source) if args.follow else None
        if follower is not None:
            follower.start()
        await bus.start()
        task = asyncio.get_running_loop().create_task(
            pipeline.run(
                source, max_frames=args.max_frames, realtime=args.realtime or args.camera is not None
            )
        )
        signals: list[int] = []

        def on_signal(signum: int) -> None:
            signals.append(signum)
            task.cancel()

        stop = on_stop_signal(asyncio.get_running_loop(), on_signal)
        try:
            with stop:
                await task
        except asyncio.CancelledError:
            result["interrupted"] = 128 + (signals[0] if signals else signal.SIGINT)  # the exit code
            for ev in pipeline.finish():
                await bus.publish(ev)
        finally:
            if follower is not None:
                result["head_moves"] = follower.moves
                follower.stop()
            await bus.stop()

    try:
        clock.run(main())
    finally:
        source.close()
    st = pipeline.stats.to_dict()
    where = f" on {transport.url}" if args.broker else ""  # type: ignore[attr-defined]
    extra = f", head moved {result['head_moves']} times" if "head_moves" in result else ""
    print(
        f"{st['frames']} frames ({st['fps']} fps processing){where}: {st['faces_found']} faces found, "
        f"{st['faces_lost']} lost, {st['positions']} position/gaze samples {st['gaze']}{extra}",
        file=sys.stderr if not args.quiet else sys.stdout,
    )
    return int(result.get("interrupted") or 0)

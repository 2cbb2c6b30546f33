"""``hri robot serve``: a stand-in Pepper, NAOqi services over real libqi, driven by the simulated user.

``hri run SCRIPT --robot naoqi+tcp://127.0.0.1:PORT --speed X`` then runs a script on it across
the libqi boundary, as on a robot. The command prints one ``ready`` line with the real endpoint
(``--listen tcp://127.0.0.1:0`` picks a free port), serves until SIGINT/SIGTERM, then stops
cleanly (connected runs see the robot disconnect) and prints one summary line.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from framework.core.errors import ConfigError
from framework.core.registry import did_you_mean
from framework.core.signals import record_stop_signals
from framework.robots.naoqi.bridge import import_qi
from framework.robots.naoqi.config import ALL_SERVICES
from framework.robots.naoqi.errors import one_line


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "robot", help="robot tools (a stand-in Pepper for runs without the robot)", description="Robot tools."
    )
    sub = p.add_subparsers(dest="robot_command", metavar="COMMAND")
    s = sub.add_parser(
        "serve",
        help="host a stand-in Pepper driven by the simulated user",
        description="Host stand-in NAOqi services (the ones the NAOqi backend uses, with NAOqi's method "
        "names and signatures) over real libqi, driven by the simulated user: what the robot "
        "is told to say, and how, reaches the simulated user, whose reactions come back as "
        "ALMemory events. Run a script on it with: hri run SCRIPT --robot "
        "naoqi+tcp://HOST:PORT --speed X (the same X).",
    )
    s.add_argument(
        "--listen",
        default="tcp://127.0.0.1:0",
        metavar="URL",
        help="where to listen (default tcp://127.0.0.1:0: a free port, printed on the ready line)",
    )
    s.add_argument("--persona", default="talkative", metavar="P", help="simulated user's persona")
    s.add_argument(
        "--individual",
        type=int,
        default=None,
        metavar="SEED",
        help="sample an individual around the persona with this seed",
    )
    s.add_argument("--seed", type=int, default=0, help="seed of the simulated user (default 0)")
    s.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="run X times faster than real time; give the run the same --speed (default 1)",
    )
    s.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="FILE",
        help="append every NAOqi call received to FILE as JSON Lines",
    )
    s.add_argument(
        "--omit",
        action="append",
        default=[],
        metavar="SERVICE",
        help="do not host SERVICE, like a robot that lacks it (repeatable)",
    )
    s.set_defaults(func=serve)
    p.set_defaults(func=_need_command, _parser=p)


def _need_command(args: argparse.Namespace) -> int:
    args._parser.print_help(sys.stderr)
    return 2


def check_listen(url: str) -> str:
    """``url`` if it is a ``tcp://HOST:PORT`` endpoint, else a one-line :class:`ConfigError` saying
    what is wrong with the URL given."""
    scheme, sep, rest = url.partition("://")
    host, colon, port = rest.rpartition(":")
    problem = ""
    if not sep or not scheme:
        problem = "no scheme"
    elif scheme == "tcps":
        problem = "a stand-in cannot serve tcps: libqi-python cannot set a certificate"
    elif scheme != "tcp":
        problem = f"a stand-in cannot serve {scheme}"
    elif not colon or not port:
        problem = "no tcp port"
    elif not host:
        problem = "no host"
    elif not port.isdigit() or int(port) > 65535:
        problem = f"tcp port {port!r} is not 0-65535"
    if problem:
        raise ConfigError(f"--listen {url!r}: expected tcp://HOST:PORT ({problem})")
    return url


def check_omit(names: list[str]) -> tuple[str, ...]:
    """``names`` if each is a service the stand-in hosts, else a one-line :class:`ConfigError`."""
    for name in names:
        if name not in ALL_SERVICES:
            hint = did_you_mean(name, ALL_SERVICES)
            raise ConfigError(
                f"--omit {name!r}: the stand-in hosts no such NAOqi service{hint} "
                f"(it hosts {', '.join(sorted(ALL_SERVICES))})"
            )
    return tuple(names)


def serve(args: argparse.Namespace) -> int:
    from simulator.standin import SimulatedPersonDriver, StandInRobot  # keeps `hri --help` fast

    listen = check_listen(args.listen)
    if not args.speed > 0:
        raise ConfigError(f"--speed must be positive (got {args.speed})")
    omit = check_omit(args.omit)
    import_qi()  # one line where qi is missing, before the simulated user is built
    driver = SimulatedPersonDriver(args.persona, args.individual, args.seed)  # a bad persona fails here
    robot = StandInRobot(driver, speed=args.speed, record=args.record, omit=omit)
    stopped: list[int] = []  # the handler only appends: no lock that the interrupted code may hold
    restore_signals = record_stop_signals(stopped)
    try:
        try:
            url = robot.start(listen)
        except RuntimeError as exc:  # libqi: address in use, cannot resolve, ...
            raise ConfigError(f"--listen {listen!r}: cannot listen there ({one_line(str(exc))})") from None
        endpoint = url.split("://", 1)[1]
        print(
            f"ready: stand-in Pepper listening on {url} (persona {args.persona}, seed {args.seed}, "
            f"speed {args.speed:g}); run with --robot naoqi+tcp://{endpoint} --speed {args.speed:g}",
            flush=True,
        )
        while not stopped:  # the services run on libqi's threads; a signal ends the sleep at once
            time.sleep(0.5)
    finally:
        robot.stop()
        restore_signals()
    print(
        f"stand-in stopped: {len(robot.calls)} NAOqi calls, {len(robot.questions)} questions answered",
        flush=True,
    )
    return 0

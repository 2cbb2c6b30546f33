"""``hri run SCRIPT``: validate an activity script, then run it on the simulated Pepper (or on a
robot: ``--robot URL``).

The run prints a live transcript (``--quiet`` skips it), writes every bus event to ``--log``
as JSON Lines, and is reproducible byte for byte with ``--seed`` (in simulation). Ctrl-C stops it
cleanly (the robot stops speaking, the log is flushed) and exits 130; a robot lost mid-run ends it
with one line and exit 1. ``--console`` serves the operator console (docs/console.md): the run is
watched in a browser, where one operator can pause it, settle decisions and intervene; it implies
``--realtime``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from framework.app.robots import SIMULATED, robot_scheme
from framework.cli.console import make_console
from framework.cli.options import (
    TRUST_HELP,
    add_password_file_option,
    broker_from_args,
    errors_naming_flags,
    parse_key_values,
)
from framework.cli.reporting import RichReporter
from framework.core.clock import VirtualClock
from framework.core.errors import ConfigError, HriError, ValidationError
from framework.core.events import GAZE_STRATEGIES
from framework.core.numbers import format_number
from framework.interaction.reward import reward_function
from framework.robots.naoqi.errors import PasswordMissing
from framework.robots.naoqi.url import PASSWORD_ENV
from framework.runtime.console.config import ConsoleConfig, deadline_problem, parse_bind
from framework.runtime.operator import AUTONOMY_LEVELS

#: Where ``--console`` serves without an address (framework.runtime.console.config's default).
CONSOLE_DEFAULT = "127.0.0.1:8765"

#: The exit code of a run stopped by Ctrl-C (128 + SIGINT); SIGTERM gives 143 (128 + SIGTERM).
EXIT_INTERRUPTED = 130


def _trust_help() -> str:
    return TRUST_HELP


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "run",
        help="run an activity script on the simulated robot (or a real one: --robot)",
        description="Validate SCRIPT, then run it on the simulated Pepper with a simulated user, printing "
        "a live transcript. Virtual time by default (an interview takes milliseconds); "
        "--realtime or --speed for wall-clock time. With --robot URL it runs on a robot "
        "(Pepper through NAOqi, or a stand-in from 'hri robot serve'), in wall-clock time, "
        "with the robot's perception; see docs/pepper.md.",
    )
    p.add_argument("script", type=Path, metavar="SCRIPT", help="activity script (YAML)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    p.add_argument("--realtime", action="store_true", help="run in wall-clock time instead of virtual time")
    p.add_argument(
        "--speed",
        type=float,
        default=None,
        metavar="X",
        help="wall-clock run X times faster than real time (implies --realtime)",
    )
    p.add_argument(
        "--log", type=Path, default=None, metavar="FILE", help="write every bus event as JSON Lines to FILE"
    )
    p.add_argument(
        "--log-timings",
        action="store_true",
        help="also record wall-clock compute times in the log (decision compute_ms, "
        "adaptation compute_s); same-seed logs then differ in those fields only",
    )
    p.add_argument(
        "--decision",
        default="mpc",
        metavar="NAME",
        help="decision module (default mpc; also random, fixed, ...)",
    )
    p.add_argument("--model", type=Path, default=None, metavar="FILE", help="user model file for the MPC")
    p.add_argument("--trust-model", action="store_true", help=_trust_help())
    p.add_argument("--horizon", type=int, default=None, metavar="H", help="MPC prediction horizon")
    p.add_argument("--adapt", action="store_true", help="let the decision module adapt between talks")
    p.add_argument(
        "--talks",
        type=int,
        default=1,
        metavar="N",
        help="run the script N times with the same simulated person (default 1)",
    )
    p.add_argument(
        "--persona",
        default=None,
        metavar="P",
        help="simulated user's persona (default talkative; not with --robot)",
    )
    p.add_argument(
        "--individual",
        type=int,
        default=None,
        metavar="SEED",
        help="sample an individual around the persona with this seed (not with --robot)",
    )
    p.add_argument(
        "--robot",
        default=SIMULATED,
        metavar="URL",
        help="the robot: sim (default: the simulated Pepper and user), naoqi://nao@HOST "
        "(NAOqi 2.9, tcps:9503, login) or naoqi+tcp://HOST[:PORT] (NAOqi 2.5, tcp:9559; "
        "a stand-in robot); implies --realtime. --speed only against a stand-in "
        "started with the same --speed",
    )
    p.add_argument(
        "--robot-password-file",
        type=Path,
        default=None,
        metavar="FILE",
        help=f"the robot's password (NAOqi 2.9 login) on the first line of FILE (or the user "
        f"and the password on two lines; chmod 600); else ${PASSWORD_ENV}. A password "
        f"in the URL is visible in 'ps'",
    )
    p.add_argument(
        "--robot-option",
        action="append",
        default=[],
        metavar="K=V",
        help="a robot backend setting (repeatable; V parsed as JSON when it can be), e.g. "
        "--robot-option max_volume=0.6 --robot-option language=French",
    )
    p.add_argument(
        "--gaze-strategy",
        choices=GAZE_STRATEGIES,
        default=None,
        help="fix the robot's gaze strategy (default: drawn per talk from the seed)",
    )
    p.add_argument(
        "--broker",
        default=None,
        metavar="URL",
        help="distribute the bus over MQTT (mqtt://host:port); implies --realtime",
    )
    add_password_file_option(p)
    p.add_argument(
        "--actions",
        action="append",
        default=[],
        metavar="MODULE",
        help="import custom actions from a module or .py file (repeatable)",
    )
    p.add_argument(
        "--var",
        action="append",
        default=[],
        metavar="K=V",
        help="set a script variable (repeatable; V is parsed as JSON when it can be)",
    )
    p.add_argument(
        "--decision-option",
        action="append",
        default=[],
        metavar="K=V",
        help="pass an option to the decision module (repeatable; V is parsed as JSON "
        "when it can be), e.g. --decision-option deadline_s=1.5 "
        "--decision-option fallback=random",
    )
    p.add_argument(
        "--reward-option",
        action="append",
        default=[],
        metavar="K=V",
        help="change the run's reward (Eq. 1), which scores every decision: alpha (emotions) and/or "
        "beta (gaze directions), each a JSON object of coefficients replacing the paper's, e.g. "
        "--reward-option 'alpha={\"happy\": 8}'; the MPC plans with it too, unless its own "
        "reward option is given",
    )
    p.add_argument(
        "--top",
        type=int,
        default=3,
        metavar="N",
        help="candidates (with their predicted reaction) shown per decision, and emotion/gaze "
        "shares per round, in the transcript; 0 shows all 14 candidates (default 3)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no transcript, one summary line")
    c = p.add_argument_group("operator console (docs/console.md)")
    c.add_argument(
        "--console",
        nargs="?",
        const=CONSOLE_DEFAULT,
        default=None,
        metavar="[HOST:]PORT",
        help=f"serve the operator console at [HOST:]PORT (default {CONSOLE_DEFAULT}): watch the "
        "run in a browser, pause it, confirm or replace decisions, say or do things; implies "
        "--realtime (--speed X runs X times faster); off loopback a token is required",
    )
    c.add_argument(
        "--console-autonomy",
        choices=AUTONOMY_LEVELS,
        default=None,
        help="who decides at the start: auto (the module), confirm (the operator approves or "
        "replaces each proposal before the deadline), manual (the operator picks); "
        "the operator can change it on the page (default auto)",
    )
    c.add_argument(
        "--console-deadline",
        type=float,
        default=None,
        metavar="S",
        help="wall seconds the operator has to confirm a proposal before it stands, 1 to 600 (default 10)",
    )
    c.add_argument(
        "--console-manual-timeout",
        type=float,
        default=None,
        metavar="S",
        help="in manual autonomy, wall seconds a decision waits for the operator before the "
        "module's proposal stands (default: wait until the operator chooses)",
    )
    c.add_argument(
        "--console-token-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="the console's access token (first line of FILE; else $HRI_CONSOLE_TOKEN; else a new "
        "one is printed once when binding off loopback); a given token is required on "
        "loopback too",
    )
    c.add_argument(
        "--console-wait",
        action="store_true",
        default=None,
        help="start the first talk only once a browser shows the console",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from framework.app.session import Session, SessionConfig  # keeps `hri --help` fast (jsonschema, rich)

    options: dict[str, Any] = parse_key_values(args.decision_option, "--decision-option")
    flags: dict[str, str] = {}  # the decision options set by a flag: errors name the flag
    # the flags that are decision options: giving one both ways is an error, not a silent choice
    for name, flag, value in (
        ("model", "--model", args.model),
        ("trust", "--trust-model", True if args.trust_model else None),
        ("horizon", "--horizon", args.horizon),
        ("adapt", "--adapt", True if args.adapt else None),
    ):
        if value is None:
            continue
        if name in options:
            raise ConfigError(
                f"{flag} and --decision-option {name}={json.dumps(options[name])} both set the decision "
                f"module's option {name!r}: give one of them"
            )
        options[name] = value
        flags[name] = flag
    try:
        reward = reward_function(parse_key_values(args.reward_option, "--reward-option") or None)
    except ConfigError as exc:
        raise ConfigError(f"--reward-option: {exc}") from None
    if robot_scheme(args.robot) is not None and (args.persona is not None or args.individual is not None):
        raise ConfigError(
            "--persona and --individual choose the simulated user; with --robot the person is "
            "the one in front of the robot (a stand-in's: hri robot serve --persona ...)"
        )
    console = make_console()
    operator_console = _console_config(args)
    cfg = SessionConfig(
        script=args.script,
        seed=args.seed,
        realtime=args.realtime or args.speed is not None or operator_console is not None,
        speed=args.speed if args.speed is not None else 1.0,
        decision=args.decision,
        decision_options=options,
        talks=args.talks,
        persona=args.persona or "talkative",
        individual=args.individual,
        log=args.log,
        log_timings=args.log_timings,
        transcript=not args.quiet,
        broker=broker_from_args(args.broker, args.password_file) if args.broker else None,
        actions_modules=list(args.actions),
        variables=parse_key_values(args.var, "--var"),
        gaze_strategy=args.gaze_strategy,
        console=console,
        transcript_top=args.top,
        reporter=RichReporter(make_console(stderr=True)),
        operator_console=operator_console,
        robot=args.robot,
        robot_password_file=args.robot_password_file,
        robot_options=parse_key_values(args.robot_option, "--robot-option"),
        reward=reward,
    )
    session = Session(cfg)
    try:
        session.prepare()  # the script is parsed and validated once, here
    except PasswordMissing as exc:
        raise HriError(f"{exc}; or with --robot-password-file FILE") from None
    except ValidationError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        n = len(exc.problems)
        files = sorted({p.file for p in exc.problems})
        if files == [str(args.script)]:
            print(
                f"error: {args.script} has {n} problem{'s' if n != 1 else ''}; not running it "
                f"(check with: hri validate {args.script})",
                file=sys.stderr,
            )
        else:  # e.g. the persona file: not the script's problems
            print(
                f"error: {n} problem{'s' if n != 1 else ''} in {', '.join(files)}; not running {args.script}",
                file=sys.stderr,
            )
        return 1
    with errors_naming_flags(flags):  # the module is built (its options checked) as the run starts
        result = session.run()
    if session.transcript is not None:
        session.transcript.print_summary()
    rounds = sum(t.rounds for t in result.outcomes)
    decisions = sum(t.decisions for t in result.outcomes)
    rewards = [r for t in result.outcomes for r in t.rewards]
    mean = f", mean reward {format_number(sum(rewards) / len(rewards), '+.3f')}" if rewards else ""
    where = f"; {result.events_logged} events logged to {result.log}" if result.log else ""
    time_kind = "virtual" if isinstance(session.clock, VirtualClock) else "clock"
    line = (
        f"{len(result.outcomes)} talk(s), {rounds} rounds, {decisions} decisions{mean}{where} "
        f"({result.clock_s:.1f} s {time_kind} time, {result.wall_s - result.setup_s:.2f} s wall"
        f"{_setup_note(result.setup_s)})"
    )
    per_talk = [t.rewards for t in result.outcomes]
    if len(per_talk) > 1 and rewards:  # the learning curve of an adapting module
        curve = " ".join(format_number(sum(r) / len(r), "+.2f") if r else "n/a" for r in per_talk)
        console.print(f"mean reward per decision, talk by talk: {curve}", soft_wrap=True)
    if result.interrupted:
        print(f"interrupted: {line}; log flushed" if result.log else f"interrupted: {line}", file=sys.stderr)
        return 128 + result.interrupted_by if result.interrupted_by else EXIT_INTERRUPTED
    if result.error is not None:  # the robot was lost or failed: one line, the log says where it stopped
        print(f"error: {result.error} - {line}", file=sys.stderr)
        return 1
    if result.stopped_by:  # the operator ended the talk on purpose: not a failure
        console.print(f"stopped by the operator ({result.stopped_by}): {line}", highlight=False)
        return 0
    failed = [(i, t) for i, t in enumerate(result.outcomes) if t.status != "completed"]
    if failed:
        for i, t in failed:
            print(f"error: talk {i + 1} {t.status}: {t.error or 'no detail'}", file=sys.stderr)
        return 1
    console.print(line, highlight=False)
    return 0


#: The options that only mean something with ``--console`` (argparse dest -> flag).
CONSOLE_OPTIONS = {
    "console_autonomy": "--console-autonomy",
    "console_deadline": "--console-deadline",
    "console_manual_timeout": "--console-manual-timeout",
    "console_token_file": "--console-token-file",
    "console_wait": "--console-wait",
}


def _console_config(args: argparse.Namespace) -> ConsoleConfig | None:
    """The operator console's configuration from the ``--console*`` options (None without
    ``--console``; any other ``--console-*`` option without it is an error, not ignored)."""
    if args.console_deadline is not None:
        problem = deadline_problem("--console-deadline", args.console_deadline)
        if problem:
            raise ConfigError(problem)
    timeout = args.console_manual_timeout
    if timeout is not None and not 0 < timeout < math.inf:
        raise ConfigError(f"--console-manual-timeout must be a positive number of seconds (got {timeout:g})")
    if args.console is None:
        flags = [flag for dest, flag in CONSOLE_OPTIONS.items() if getattr(args, dest) is not None]
        if flags:
            raise ConfigError(f"{flags[0]} needs --console (without it the run has no operator console)")
        return None
    try:
        host, port = parse_bind(args.console)
    except ConfigError as exc:
        raise ConfigError(f"--console: {exc}") from None
    given = {
        "token_file": args.console_token_file,
        "autonomy": args.console_autonomy,
        "confirm_deadline_s": args.console_deadline,
        "manual_timeout_s": timeout,
        "wait_for_viewer": args.console_wait,
    }
    return ConsoleConfig(host=host, port=port, **{k: v for k, v in given.items() if v is not None})


def _setup_note(setup_s: float) -> str:
    """The decision module's setup (the first run builds the default model), reported apart."""
    return f", plus {setup_s:.1f} s preparing the decision module" if setup_s >= 0.5 else ""

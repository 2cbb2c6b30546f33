"""``hri serve decision``: run the adaptive decision module as a service on an MQTT broker.

Robots connect with ``hri run SCRIPT --broker URL --decision remote``. The service prints one
``ready`` line when it is subscribed, logs new clients, and on SIGINT/SIGTERM stops cleanly and
prints its counters as one JSON line (also written to ``--stats FILE``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path
from typing import Any

from framework.cli.options import (
    TRUST_HELP,
    add_password_file_option,
    broker_from_args,
    errors_naming_flags,
    parse_key_values,
)
from framework.core.bus import EventBus
from framework.core.clock import WallClock
from framework.core.errors import ConfigError
from framework.core.signals import on_stop_signal
from framework.decision.service import REQUEST_PATTERN, DecisionService, ServiceLimits


def _trust_help() -> str:
    return TRUST_HELP


def register(subparsers: Any) -> None:

    p = subparsers.add_parser(
        "serve",
        help="run a service (the decision module) on an MQTT broker",
        description="Run a part of the platform as a service on an MQTT broker.",
    )
    sub = p.add_subparsers(dest="service", metavar="SERVICE")
    d = sub.add_parser(
        "decision",
        help="the adaptive decision module as a service",
        description="Answer decision requests from robots (hri run --decision remote) over "
        "MQTT. Each robot (client id) gets its own decision module and user-model "
        "state; retried requests are answered once and never applied twice.",
    )
    d.add_argument(
        "--broker",
        required=True,
        metavar="URL",
        help="mqtt://[user[:password]@]host[:port] or mqtts://... (TLS)",
    )
    add_password_file_option(d)
    d.add_argument(
        "--model",
        type=Path,
        default=None,
        metavar="FILE",
        help="user model file (hri train); required by the mpc module",
    )
    d.add_argument("--trust-model", action="store_true", help=_trust_help())
    d.add_argument(
        "--horizon",
        type=int,
        default=None,
        metavar="H",
        help="MPC prediction horizon (default: the module's, 1 for mpc)",
    )
    d.add_argument(
        "--module",
        default="mpc",
        metavar="NAME",
        help="decision module to serve (default mpc; random and fixed need no model)",
    )
    d.add_argument("--adapt", action="store_true", help="let each client's module adapt between talks")
    d.add_argument("--seed", type=int, default=0, help="seed of the modules' random choices (default 0)")
    d.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="K=V",
        help="extra keyword option for the module (V parsed as JSON when it can be; repeatable)",
    )
    d.add_argument("--prefix", default="hri", help="MQTT topic prefix (default hri)")
    d.add_argument("--client-id", default=None, help="MQTT client id (default: unique per process)")
    d.add_argument("--ca-file", default=None, help="CA certificate for mqtts:// brokers")
    d.add_argument("--cert-file", default=None, help="client certificate for mqtts://")
    d.add_argument("--key-file", default=None, help="client key for mqtts://")
    d.add_argument("--insecure", action="store_true", help="mqtts:// without host name verification")
    d.add_argument(
        "--cache-size",
        type=int,
        default=ServiceLimits.cache_size,
        metavar="N",
        help=f"replies remembered per client for answering retries (default {ServiceLimits.cache_size})",
    )
    d.add_argument(
        "--max-clients",
        type=int,
        default=ServiceLimits.max_clients,
        metavar="N",
        help=f"clients (robots) kept at once (default {ServiceLimits.max_clients})",
    )
    d.add_argument(
        "--client-idle",
        type=float,
        default=ServiceLimits.client_idle_s,
        metavar="S",
        help="forget a client idle for S seconds, and let another run take its id "
        f"(default {ServiceLimits.client_idle_s:g})",
    )
    d.add_argument(
        "--client-queue",
        type=int,
        default=ServiceLimits.client_queue,
        metavar="N",
        help=f"requests waiting per client; more are dropped (default {ServiceLimits.client_queue})",
    )
    d.add_argument(
        "--client-rate",
        type=float,
        default=ServiceLimits.client_rate,
        metavar="R",
        help="requests per second per client, in bursts of --client-burst; more are dropped "
        "(default 0: no rate limit)",
    )
    d.add_argument(
        "--client-burst",
        type=int,
        default=ServiceLimits.client_burst,
        metavar="N",
        help=f"burst of the per-client rate limit (default {ServiceLimits.client_burst})",
    )
    d.add_argument(
        "--decision-deadline",
        type=float,
        default=ServiceLimits.decision_deadline_s,
        metavar="S",
        help="answer a decision that takes longer than S wall seconds with an error (the robot "
        f"falls back locally; default {ServiceLimits.decision_deadline_s:g})",
    )
    d.add_argument(
        "--stats", type=Path, default=None, metavar="FILE", help="write the counters as JSON on exit"
    )
    d.set_defaults(func=serve_decision)
    p.set_defaults(func=_need_service, _parser=p)


def _need_service(args: argparse.Namespace) -> int:
    args._parser.print_help(sys.stderr)
    return 2


def serve_decision(args: argparse.Namespace) -> int:
    from framework.mqtt.transport import MqttTransport  # keeps `hri --help` fast: aiomqtt

    options = parse_key_values(args.option, "--option")
    if args.adapt:
        options["adapt"] = True
    if args.module == "mpc" and args.model is None:
        raise ConfigError(
            "hri serve decision: the mpc module needs --model FILE (train one with 'hri train')"
        )
    limits = ServiceLimits(
        max_clients=args.max_clients,
        client_idle_s=args.client_idle,
        client_queue=args.client_queue,
        client_rate=args.client_rate,
        client_burst=args.client_burst,
        cache_size=args.cache_size,
        decision_deadline_s=args.decision_deadline,
    )
    limit_flags = {
        "max_clients": "--max-clients",
        "client_idle_s": "--client-idle",
        "client_queue": "--client-queue",
        "client_rate": "--client-rate",
        "client_burst": "--client-burst",
        "cache_size": "--cache-size",
        "decision_deadline_s": "--decision-deadline",
    }
    with errors_naming_flags(limit_flags):
        limits.check()
    # the module's options set by a flag: its errors (at start) name the flag
    module_flags = {"horizon": "--horizon"} if args.horizon is not None else {}
    transport = MqttTransport(
        broker_from_args(args.broker, args.password_file),
        prefix=args.prefix,
        client_id=args.client_id,
        ca_file=args.ca_file,
        cert_file=args.cert_file,
        key_file=args.key_file,
        insecure=True if args.insecure else None,
        forward_topics=("decision/#", "planner/log"),
        remote_topics=(REQUEST_PATTERN,),  # a refused subscription fails the start (broker ACL)
        fair_receive=True,  # one request topic per client: each client's backlog is its own
    )
    clock = WallClock()
    summary: dict[str, Any] = {}

    async def main() -> None:
        bus = EventBus(clock, transport, origin=transport.client_id)
        service = DecisionService(
            bus,
            module=args.module,
            model=args.model,
            trust=args.trust_model,
            horizon=args.horizon,
            seed=args.seed,
            options=options,
            limits=limits,
        )
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        # before loading: a signal then stops at once; a second one interrupts hard
        with on_stop_signal(loop, lambda signum: stop.set()):
            await _serve(service, bus, stop)

    async def _serve(service: DecisionService, bus: EventBus, stop: asyncio.Event) -> None:
        await service.start()  # loads the model before we connect: a bad file fails fast
        try:
            await bus.start()
        except BaseException:
            await service.stop()
            raise
        try:
            print(
                f"decision service ready on {transport.url} (prefix {args.prefix!r}, module {args.module}"
                f"{', model ' + str(args.model) if args.model else ''}"
                f"{', horizon ' + str(args.horizon) if args.horizon is not None else ''})",
                flush=True,
            )
            await stop.wait()
        finally:
            # Whatever the service received, it stops with its counters.
            try:
                await service.stop()
            finally:
                summary.update(service.summary())
                summary["transport"] = transport.stats()
                await bus.stop()

    with errors_naming_flags(module_flags):
        clock.run(main())
    line = json.dumps(summary, sort_keys=True)
    print(line, flush=True)
    if args.stats is not None:
        args.stats.write_text(line + "\n")
    return 0

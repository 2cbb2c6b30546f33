"""A client that floods the decision service with valid requests, for tests and benchmarks.

``python tests/support/flood.py URL CLIENT RATE COUNT [PREFIX]`` sends COUNT decide requests (each with
a new id, so none is a retry) as client CLIENT at RATE requests per second, QoS 0, through its
own MQTT connection, then prints how many it sent and exits. Bounded in count and so in time.
"""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root, run as a script

import aiomqtt  # noqa: E402

from framework.core.events import DecisionRequest, Message  # noqa: E402
from framework.decision.module import DecisionContext  # noqa: E402
from framework.interaction.expressive_state import ExpressiveState  # noqa: E402
from framework.interaction.observation import RoundObservation  # noqa: E402
from framework.mqtt.broker_url import parse_broker_url  # noqa: E402


async def flood(url: str, client: str, rate: float, count: int, prefix: str = "hri") -> int:
    u = parse_broker_url(url)
    ctx = DecisionContext(RoundObservation(), ExpressiveState()).to_dict()
    topic = f"{prefix}/decision/request/{client}"
    async with aiomqtt.Client(
        u.host,
        u.port,
        username=u.username,
        password=u.password,
        identifier=client,
        protocol=aiomqtt.ProtocolVersion.V5,
    ) as c:
        start = time.perf_counter()
        for i in range(count):
            delay = start + i / rate - time.perf_counter()
            if delay > 0:
                await asyncio.sleep(delay)
            ev = DecisionRequest(request_id=f"{client}:{i}", client=client, context=ctx, run="flood")
            await c.publish(topic, Message(ev.topic, ev, 0.0, i, origin=client).to_json(), qos=0)
    return count


if __name__ == "__main__":
    url, client, rate, count = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
    prefix = sys.argv[5] if len(sys.argv) > 5 else "hri"
    sent = asyncio.run(flood(url, client, rate, count, prefix))
    print(f"sent {sent}", flush=True)

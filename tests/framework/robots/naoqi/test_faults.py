"""Faults of the backend: unreachable robot, refused login, missing service, a hanging call, a robot
that dies (the same faults through ``hri run`` are in test_run.py)."""

from __future__ import annotations

import asyncio
import time

import pytest

from framework.core.bus import EventBus
from framework.core.clock import WallClock
from framework.core.events import ErrorEvent
from framework.robots.naoqi.bridge import _AuthenticatorFactory, classify_connect_error
from framework.robots.naoqi.config import NaoqiConfig
from framework.robots.naoqi.errors import (
    CallTimeout,
    LoginRefused,
    RobotDisconnected,
    RobotUnreachable,
    ServiceMissing,
)
from framework.robots.naoqi.robot import NaoqiRobot
from framework.robots.naoqi.url import parse_robot_url
from simulator.standin import ScriptedPersonDriver, StandInRobot
from tests.support.mosquitto import free_port
from tests.support.naoqi_standin import (
    SECRET,
    SPEED,
    Env,
    connect,
    robot_url,
    run,
    wait_for_call,
    with_robot,
)


async def _setup(url: str, config: NaoqiConfig | None = None) -> NaoqiRobot:
    clock = WallClock(SPEED)
    bus = EventBus(clock)
    await bus.start()
    robot = NaoqiRobot(url, config or NaoqiConfig(connect_timeout_s=5.0))
    try:
        await robot.setup(bus, clock)
    finally:
        await bus.stop()
    return robot


def test_unreachable_robot_fails_fast_with_a_clear_message() -> None:
    port = free_port()
    t0 = time.monotonic()
    with pytest.raises(RobotUnreachable) as e:
        run(_setup(f"naoqi+tcp://127.0.0.1:{port}"), 30)
    assert time.monotonic() - t0 < 5.0
    text = str(e.value)
    assert f"127.0.0.1:{port}" in text and "Connection refused" in text and "\n" not in text


def test_unreachable_with_login_never_shows_the_password() -> None:
    port = free_port()
    with pytest.raises(RobotUnreachable) as e:
        run(_setup(f"naoqi://nao:{SECRET}@127.0.0.1:{port}"), 30)
    assert SECRET not in str(e.value) and SECRET not in repr(e.value)


def test_tls_against_a_plain_robot_is_a_clear_error(standin: StandInRobot) -> None:
    port = standin.url.rsplit(":", 1)[1]
    with pytest.raises(RobotUnreachable) as e:
        run(_setup(f"naoqi://nao:{SECRET}@127.0.0.1:{port}"), 30)
    assert SECRET not in str(e.value) and "127.0.0.1" in str(e.value) and "naoqi+tcp" in str(e.value)


def test_login_refused_classification() -> None:
    # the stand-in cannot refuse a login (no server-side authentication in libqi-python, see
    # docs/pepper.md); this is libqi's server message (Server::handleCapabilities) as the client sees it
    url = parse_robot_url(f"naoqi://nao:{SECRET}@10.0.0.9", environ={})
    err = classify_connect_error("Authentication failed: PAM Authentication failed. [1.0]", url)
    assert isinstance(err, LoginRefused) and "refused the login" in str(err) and SECRET not in str(err)
    assert isinstance(classify_connect_error("Connect error: 111: Connection refused", url), RobotUnreachable)


def test_the_login_libqi_gets_and_never_shows() -> None:
    """What libqi's client authenticator hands the robot (libqi-python's authentication example)."""
    factory = _AuthenticatorFactory("nao", SECRET)
    assert factory.newAuthenticator().initialAuthData() == {"user": "nao", "token": SECRET}
    assert SECRET not in repr(factory) and SECRET not in repr(factory.newAuthenticator())


def test_missing_service_is_named() -> None:
    standin = StandInRobot(ScriptedPersonDriver([]), speed=SPEED, omit=("ALGazeAnalysis", "ALTracker"))
    standin.start()
    try:
        url = robot_url(standin)
        with pytest.raises(ServiceMissing) as e:
            run(_setup(url), 30)
        assert e.value.services == ("ALTracker", "ALGazeAnalysis")
        assert "ALGazeAnalysis (gaze samples)" in str(e.value)
        relaxed = NaoqiConfig(optional_services=frozenset({"ALGazeAnalysis", "ALTracker"}))
        robot = run(_setup(url, relaxed), 30)
        assert "ALGazeAnalysis" not in robot.available
        run(robot.shutdown(), 30)
    finally:
        standin.stop()


def test_hanging_call_is_bounded_and_the_robot_goes_on(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "stare")
        standin.stall("ALTextToSpeech", "setVolume")
        t0 = time.monotonic()
        with pytest.raises(CallTimeout) as e:
            await env.robot.apply_adaptive("louder")
        assert 0.4 <= time.monotonic() - t0 < 20.0  # 0.5 s bound; generous for a loaded machine
        assert (e.value.service, e.value.method) == ("ALTextToSpeech", "setVolume")
        assert "did not answer within 0.5 s" in str(e.value)
        standin.release()
        await env.robot.say("Still here.")  # other calls were never blocked
        assert standin.calls_of("ALAnimatedSpeech", "say")

    with_robot(standin, body, NaoqiConfig(call_timeout_s=0.5))


def test_robot_killed_during_speech_ends_the_call_cleanly() -> None:
    standin = StandInRobot(ScriptedPersonDriver([]), speed=SPEED)
    standin.start()

    async def main() -> None:
        env = await connect(standin)
        try:
            task = asyncio.ensure_future(env.robot.say("A long sentence that takes a while to say. " * 10))
            await wait_for_call(standin, "ALAnimatedSpeech", "say")
            standin.kill()
            with pytest.raises(RobotDisconnected) as e:
                await asyncio.wait_for(task, 10.0)
            # the call in flight sees the service go, or the connection: whichever libqi tells first
            message = str(e.value)
            assert (
                message.startswith("lost ")
                and "on the robot at" in message
                or "lost the connection" in message
            ), message
            await env.wait_event(ErrorEvent)
            with pytest.raises(RobotDisconnected):  # later calls fail at once, clearly
                await env.robot.apply_adaptive("louder")
        finally:
            await env.robot.shutdown()
            await env.bus.stop()

    try:
        run(main(), 60)
    finally:
        standin.stop()

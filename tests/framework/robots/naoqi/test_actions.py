"""Every action's NAOqi calls and arguments, over real libqi against the stand-in robot.

The expected calls are the table of docs/pepper.md ("What each action does on the robot")."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from framework.core.events import (
    ActionExecuted,
    HeadMoved,
    RobotSpeechFinished,
    RobotSpeechStarted,
    RobotStateChanged,
)
from framework.interaction.expressive_state import ADAPTIVE_ACTIONS
from framework.robots.naoqi.config import NaoqiConfig
from simulator.standin import StandInRobot
from tests.support.naoqi_standin import Env, wait_for_call, with_robot

#: Calls that are not the rendering of an action (perception polling, announcements).
NOISE = {("ALMemory", "getData"), ("ALMemory", "raiseEvent"), ("ALMemory", "subscriber")}


def setters(standin: StandInRobot, since: int) -> list[tuple[str, str, tuple[Any, ...]]]:
    return [
        (c.service, c.method, c.args) for c in standin.calls[since:] if (c.service, c.method) not in NOISE
    ]


ACTION_CALLS: dict[str, tuple[list[str], list[tuple[str, str, tuple[Any, ...]]]]] = {
    # action: (actions applied before it, the calls it must make)
    "nothing": ([], []),
    "louder": ([], [("ALTextToSpeech", "setVolume", (0.9,))]),
    "quieter": ([], [("ALTextToSpeech", "setVolume", (0.5,))]),
    "gesture_normal": (
        ["gesture_vivid"],
        [("ALAnimatedSpeech", "setBodyLanguageModeFromStr", ("contextual",))],
    ),
    "gesture_calm": ([], [("ALAnimatedSpeech", "setBodyLanguageModeFromStr", ("disabled",))]),
    "gesture_vivid": ([], [("ALAnimatedSpeech", "setBodyLanguageModeFromStr", ("random",))]),
    "faster": ([], [("ALTextToSpeech", "setParameter", ("speed", 121.4))]),
    "slower": ([], [("ALTextToSpeech", "setParameter", ("speed", 78.6))]),
    "pitch_higher": ([], []),  # rendered by the \vct=\ tag of the next utterance
    "pitch_lower": ([], []),
    "movements_off": (
        [],
        [
            ("ALMotion", "setBreathEnabled", ("Body", False)),
            ("ALBackgroundMovement", "setEnabled", (False,)),
            ("ALListeningMovement", "setEnabled", (False,)),
        ],
    ),
    "movements_on": (
        ["movements_off"],
        [
            ("ALMotion", "setBreathEnabled", ("Body", True)),
            ("ALBackgroundMovement", "setEnabled", (True,)),
            ("ALListeningMovement", "setEnabled", (True,)),
        ],
    ),
    "gaze_off": ([], [("ALBasicAwareness", "setEnabled", (False,)), ("ALTracker", "stopTracker", ())]),
    "gaze_on": (
        ["gaze_off"],
        [
            ("ALBasicAwareness", "setEngagementMode", ("FullyEngaged",)),
            ("ALBasicAwareness", "setTrackingMode", ("Head",)),
            ("ALBasicAwareness", "setEnabled", (True,)),
            ("ALBasicAwareness", "resumeAwareness", ()),
        ],
    ),
}


def test_every_adaptive_action_is_covered() -> None:
    assert set(ACTION_CALLS) == set(ADAPTIVE_ACTIONS)


@pytest.mark.parametrize("action", list(ACTION_CALLS))
def test_adaptive_action_calls(standin: StandInRobot, action: str) -> None:
    before, expected = ACTION_CALLS[action]

    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "stare")  # stare: no timed head movements in the call log
        for a in before:
            await env.robot.apply_adaptive(a)
        mark = len(standin.calls)
        new = await env.robot.apply_adaptive(action)
        assert setters(standin, mark) == expected
        assert ("AdaptiveHRI/AdaptiveAction", action) in standin.robot_events
        changed = await env.wait_event(RobotStateChanged, cause=action)
        assert changed.state == new.to_dict()
        await env.wait_event(ActionExecuted, name=action, adaptive=True)
        if action.startswith("pitch_"):
            await env.robot.say("Fine.")
            text = standin.calls_of("ALAnimatedSpeech", "say")[-1].args[0]
            assert text.startswith("\\vct=110\\ " if action == "pitch_higher" else "\\vct=90\\ ")

    with_robot(standin, body)


def test_bounded_actions_send_nothing_more(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "stare")
        await env.robot.apply_adaptive("louder")
        mark = len(standin.calls)
        state = await env.robot.apply_adaptive("louder")  # already 'high'
        assert state.volume == "high" and setters(standin, mark) == []

    with_robot(standin, body)


def test_max_volume_bounds_what_is_sent(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "stare")
        await env.robot.apply_adaptive("louder")
        assert standin.calls_of("ALTextToSpeech", "setVolume")[-1].args == (0.8,)

    with_robot(standin, body, NaoqiConfig(max_volume=0.8))


def test_talk_start_renders_the_whole_default_state(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        mark = len(standin.calls)
        await env.robot.start_talk(2, "stare")
        got = setters(standin, mark)
        assert ("ALTextToSpeech", "setVolume", (0.7,)) in got
        assert ("ALTextToSpeech", "setParameter", ("speed", 100.0)) in got
        assert ("ALAnimatedSpeech", "setBodyLanguageModeFromStr", ("contextual",)) in got
        assert ("ALMotion", "setBreathEnabled", ("Body", True)) in got
        assert ("ALBasicAwareness", "setEngagementMode", ("FullyEngaged",)) in got
        assert ("AdaptiveHRI/TalkStarted", [2, "stare"]) in standin.robot_events

    with_robot(standin, body)


@pytest.mark.parametrize(
    ("strategy", "mode"), [("stare", "FullyEngaged"), ("human", "SemiEngaged"), ("random", "Unengaged")]
)
def test_gaze_strategies(standin: StandInRobot, strategy: str, mode: str) -> None:
    async def body(env: Env) -> None:
        await env.robot.start_talk(0, strategy)
        assert standin.calls_of("ALBasicAwareness", "setEngagementMode")[-1].args == (mode,)
        assert standin.services.awareness.enabled and standin.services.awareness.tracking == "Head"
        if strategy == "stare":
            return
        # human: an aversion after 3-6 s of contact; random: a head direction at once
        await wait_for_call(standin, "ALMotion", "setAngles")
        angles = standin.calls_of("ALMotion", "setAngles")[0]
        assert angles.args[0] == ["HeadYaw", "HeadPitch"] and angles.args[2] == 0.1
        if strategy == "human":
            assert standin.calls_of("ALBasicAwareness", "pauseAwareness")
            assert abs(angles.args[1][0]) == pytest.approx(0.35) and angles.args[1][1] == pytest.approx(0.2)
            await wait_for_call(standin, "ALBasicAwareness", "resumeAwareness", count=2)

    with_robot(standin, body)


def test_say_animated_with_style_pitch_and_events(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "stare")
        await env.robot.apply_adaptive("gesture_vivid")
        duration = await env.robot.say("How are you today?", question=True)
        call = standin.calls_of("ALAnimatedSpeech", "say")[-1]
        assert call.args == ("\\vct=100\\ How are you today?", {"bodyLanguageMode": "random"})
        assert duration > 0
        started = await env.wait_event(RobotSpeechStarted, text="How are you today?")
        assert started.question and started.duration > 0
        await env.wait_event(RobotSpeechFinished, text="How are you today?")
        assert ("AdaptiveHRI/QuestionAsked", "How are you today?") in standin.robot_events
        await env.robot.say("Thank you.")
        assert standin.robot_events.count(("AdaptiveHRI/QuestionAsked", "Thank you.")) == 0

    with_robot(standin, body)


def test_speech_markup_in_the_text_never_reaches_the_robot(standin: StandInRobot) -> None:
    """An operator's (or a script's) text could set the volume past the limit or start a
    behaviour with NAOqi's own markup; the words around it are still said."""
    injected = "Hello \\vol=100\\ ^run(animations/Stand/Gestures/Hey_1) \\rspd=400\\ done"

    async def body(env: Env) -> None:
        await env.robot.say(injected)
        call = standin.calls_of("ALAnimatedSpeech", "say")[-1]
        assert call.args[0] == "\\vct=100\\ Hello done"
        await env.wait_event(RobotSpeechStarted, text=injected)  # the transcript shows what was asked

    with_robot(standin, body)

    async def plain(env: Env) -> None:
        await env.robot.say("^start(animations/Stand/Gestures/Hey_1) Hi \\pau=9000\\ there")
        assert standin.calls_of("ALTextToSpeech", "say")[-1].args == ("\\vct=100\\ Hi there",)

    with_robot(standin, plain, NaoqiConfig(animated_speech=False))


def test_say_plain_tts(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.robot.say("Hello.")
        assert standin.calls_of("ALTextToSpeech", "say")[-1].args == ("\\vct=100\\ Hello.",)
        assert not standin.calls_of("ALAnimatedSpeech", "say")

    with_robot(standin, body, NaoqiConfig(animated_speech=False))


def test_gestures_use_the_style_and_fall_back_to_tags(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "stare")
        await env.robot.gesture("nod")
        assert standin.calls_of("ALAnimationPlayer", "run")[-1].args == ("animations/Stand/Gestures/Yes_2",)
        await env.robot.apply_adaptive("gesture_calm")
        await env.robot.gesture("nod")
        assert standin.calls_of("ALAnimationPlayer", "run")[-1].args == ("animations/Stand/Gestures/Yes_1",)
        await env.robot.gesture("dance")
        assert standin.calls_of("ALAnimationPlayer", "runTag")[-1].args == ("dance",)
        await env.wait_event(
            ActionExecuted,
            name="gesture",
            params={"name": "dance", "style": "calm", "animation": "tag:dance"},
        )

    with_robot(standin, body)


def test_look_at_turns_the_head_within_limits(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "stare")
        await env.robot.look_at(0.3, -0.1)
        last = standin.calls_of("ALMotion", "setAngles")[-1]
        assert last.args == (["HeadYaw", "HeadPitch"], [0.3, -0.1], 0.1)
        assert standin.calls_of("ALBasicAwareness", "pauseAwareness")
        await env.robot.look_at(5.0, 1.0)
        assert standin.calls_of("ALMotion", "setAngles")[-1].args[1] == [2.0857, 0.6371]
        await env.wait_event(HeadMoved, yaw=2.0857, pitch=0.6371)

    with_robot(standin, body)


def test_state_read_back_at_setup_and_restored_at_shutdown(standin: StandInRobot) -> None:
    s = standin.services
    s.tts.volume, s.tts.params["speed"] = 0.9, 80.0
    s.animated.mode = "random"
    s.motion.breath["Body"], s.background.enabled = False, False
    s.awareness.enabled, s.awareness.engagement = False, "FullyEngaged"

    async def body(env: Env) -> None:
        st = env.robot.state
        assert (st.volume, st.speech_rate, st.pitch, st.gesture_style) == ("high", "low", "normal", "vivid")
        assert (st.movements, st.gaze, st.gaze_strategy) == (False, False, "stare")
        readback = await env.wait_event(RobotStateChanged, cause="robot_readback")
        assert readback.state == st.to_dict()
        await env.robot.start_talk(0, "human")
        assert s.tts.volume == 0.7 and s.animated.mode == "contextual" and s.awareness.enabled

    with_robot(standin, body)
    assert (s.tts.volume, s.tts.params["speed"], s.animated.mode) == (0.9, 80.0, "random")
    assert (s.motion.breath["Body"], s.background.enabled, s.awareness.enabled) == (False, False, False)
    assert s.awareness.engagement == "FullyEngaged"
    assert standin.calls_of("ALTextToSpeech", "stopAll")


def test_a_cancelled_say_stops_the_robot_speaking(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        long_text = "This is a very long sentence " * 40
        task = asyncio.ensure_future(env.robot.say(long_text))
        await wait_for_call(standin, "ALAnimatedSpeech", "say")
        task.cancel()  # what ending the talk does to the running step
        with pytest.raises(asyncio.CancelledError):
            await task
        assert standin.calls_of("ALTextToSpeech", "stopAll")

    with_robot(standin, body)


def test_stop_stops_the_speech_and_the_gaze_movements(standin: StandInRobot) -> None:
    """RobotBackend.stop() (what Ctrl-C calls first): stopAll, and no more timed head movements."""

    async def body(env: Env) -> None:
        await env.robot.start_talk(0, "random")  # random gaze: a head movement every 1-3 clock s
        await wait_for_call(standin, "ALMotion", "setAngles")
        # 1,200 words: 8.6 minutes of speech, 51 s of wall time at speed 10
        task = asyncio.ensure_future(env.robot.say("Please listen to this rather long explanation. " * 200))
        await wait_for_call(standin, "ALAnimatedSpeech", "say")
        await env.robot.stop()
        assert standin.calls_of("ALTextToSpeech", "stopAll")
        await asyncio.wait_for(task, 25.0)  # the robot stopped speaking: say returned long before its end
        assert env.robot.gaze is not None and env.robot.gaze._task is None

    with_robot(standin, body)

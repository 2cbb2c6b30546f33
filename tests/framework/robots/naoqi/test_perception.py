"""Every perception mapping: NAOqi events/keys raised by the stand-in -> framework events
(the table of docs/pepper.md, "What is perceived and how")."""

from __future__ import annotations

import asyncio

from framework.core.events import (
    EmotionSample,
    FaceFound,
    FaceLost,
    GazeSample,
    QuestionDetected,
    SilenceDetected,
    SpeechEnded,
    SpeechStarted,
)
from framework.robots.naoqi.config import NaoqiConfig
from simulator.standin import ScriptedPersonDriver, StandInRobot
from simulator.standin.person import PERSON_ID, PersonState, naoqi_effects
from tests.support.naoqi_standin import Env, running_standin, wait_for_call, with_robot

ANSWER = [
    (0.1, SpeechStarted()),
    (0.2, GazeSample(direction="contact")),
    (0.3, EmotionSample(emotion="happy")),
    (0.5, QuestionDetected()),
    (0.6, SpeechEnded(duration=0.5, text="yes")),
    (2.0, GazeSample(direction="left")),
    (2.5, EmotionSample(emotion="fear")),
]


def test_face_found_then_lost_by_empty_value_and_by_timeout(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        found = await env.wait_event(FaceFound)
        assert found.source == "naoqi" and found.face_id == 1
        standin.person.face_present = False
        standin.services.memory.emit("FaceDetected", [])  # NAOqi: empty value when the face disappears
        await env.wait_event(FaceLost, face_id=1)
        standin.person.face_present = True
        await env.wait_for(lambda m: isinstance(m.event, FaceFound) and len(env.events(FaceFound)) == 2)
        standin.person.face_present = False  # the face stops being reported, without an empty value
        t0 = env.clock.now()
        await env.wait_for(lambda m: isinstance(m.event, FaceLost) and len(env.events(FaceLost)) == 2)
        assert env.clock.now() - t0 >= 2.0  # face_lost_after_s = 3 clock seconds (minus one period)

    with_robot(standin, body)


def test_answer_maps_speech_question_gaze_emotion_and_silence() -> None:
    with running_standin(ScriptedPersonDriver(ANSWER)) as standin:

        async def body(env: Env) -> None:
            await env.wait_event(FaceFound)
            await env.robot.say("Tell me about yourself.", question=True)
            silence = await env.wait_event(SilenceDetected)
            assert silence.duration == 2.0 and silence.source == "naoqi"
            assert len(env.events(SpeechStarted)) == 1
            q = env.events(QuestionDetected)
            assert [e.text for e in q] == ["what"]  # a question without text: the spotted opener
            ended = env.events(SpeechEnded)
            assert len(ended) == 1 and ended[0].text == "yes what" and ended[0].duration > 0.2
            t_start = next(m.time for m in env.messages if isinstance(m.event, SpeechStarted))
            t_sil = next(m.time for m in env.messages if isinstance(m.event, SilenceDetected))
            assert t_sil - (t_start + ended[0].duration) >= 1.9  # 2 clock s of silence after the speech
            dirs = {e.direction for e in env.events(GazeSample)}
            assert {"contact", "left"} <= dirs
            emotions = env.events(EmotionSample)
            assert emotions and all(e.emotion == "happy" for e in emotions)  # fear is not observable
            assert all(e.confidence == 0.9 for e in emotions)

        # words may arrive after the end of the speech (separate ALMemory signals): on a loaded machine
        # give them 1.5 clock seconds (150 ms of wall time) instead of the default 0.5
        with_robot(standin, body, NaoqiConfig(asr_grace_s=1.5))


QUESTION = "How big is the team I would work with?"
UTTERANCE = f"What I like is a job done well. {QUESTION}"


def test_a_question_in_an_utterance_is_one_question_and_the_text_is_the_utterance() -> None:
    """As in simulation: the question once (not again with the whole utterance), the utterance's
    text once (the question not repeated in front of it); "What I like is ..." is no question."""
    answer = [
        (0.1, SpeechStarted()),
        (0.4, QuestionDetected(text=QUESTION)),
        (0.6, SpeechEnded(duration=0.5, text=UTTERANCE)),
    ]
    with running_standin(ScriptedPersonDriver(answer)) as standin:

        async def body(env: Env) -> None:
            await env.robot.say("Do you have any questions?", question=True)
            await env.wait_event(SilenceDetected)
            assert [e.text for e in env.events(QuestionDetected)] == [QUESTION]
            assert [e.text for e in env.events(SpeechEnded)] == [UTTERANCE]

        with_robot(standin, body, NaoqiConfig(asr_grace_s=1.5))


def test_the_standin_recognises_an_utterance_once_at_its_end() -> None:
    """ALSpeechRecognition's ``WordRecognized``: one recognition per utterance, when it ends."""
    person = PersonState()
    raised = [
        (e.key, e.value)
        for ev in (
            SpeechStarted(),
            QuestionDetected(text=QUESTION),
            QuestionDetected(),  # asked, but not in the text: added to the phrase
            SpeechEnded(text=UTTERANCE),
        )
        for e in naoqi_effects(ev, person, 0.0)
        if e.key == "WordRecognized"
    ]
    assert raised == [("WordRecognized", [f"{UTTERANCE} <...> what <...>", 0.8])]


def test_no_silence_before_the_user_spoke() -> None:
    with running_standin(ScriptedPersonDriver([(0.1, GazeSample(direction="down"))])) as standin:

        async def body(env: Env) -> None:
            await env.robot.say("Any questions?", question=True)
            await env.wait_for(lambda m: len(env.events(GazeSample)) >= 8)  # 4 clock seconds of samples
            assert not env.events(SilenceDetected)
            assert {e.direction for e in env.events(GazeSample)} == {"down"}

        with_robot(standin, body)


def test_speech_while_the_robot_speaks_is_ignored(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        task = asyncio.ensure_future(env.robot.say("I am talking for a little while now, please wait. " * 3))
        await wait_for_call(standin, "ALAnimatedSpeech", "say")
        standin.services.memory.emit("SpeechDetected", 1)
        standin.services.memory.emit("WordRecognized", ["<...> what <...>", 0.9])
        await task
        standin.services.memory.emit("SpeechDetected", 0)
        assert not env.events(SpeechStarted) and not env.events(QuestionDetected)
        assert not env.events(SpeechEnded)

    with_robot(standin, body)


def test_emotion_from_almood() -> None:
    with running_standin(ScriptedPersonDriver([(0.1, EmotionSample(emotion="sad"))])) as standin:

        async def body(env: Env) -> None:
            await env.robot.say("How was it?", question=True)
            e = await env.wait_event(EmotionSample)
            assert (e.emotion, e.confidence) == ("sad", 0.9)
            assert standin.calls_of("ALMood", "currentPersonState")
            assert not standin.calls_of("ALFaceCharacteristics", "subscribe")

        with_robot(standin, body, NaoqiConfig(emotion_source="mood"))


def test_sound_activity_holds_the_silence() -> None:
    answer = [(0.1, SpeechStarted()), (0.4, SpeechEnded(duration=0.3))]
    with running_standin(ScriptedPersonDriver(answer)) as standin:

        async def body(env: Env) -> None:
            await env.robot.say("Go on.", question=True)
            await env.wait_event(SpeechEnded)
            mem = standin.services.memory
            mem.emit("SoundDetected", [[0, 1, 0.9, 0]])  # a sound starts: no silence while it lasts
            await env.clock.sleep(4.0)  # asserting an absence needs a span of (clock) time
            assert not env.events(SilenceDetected)
            mem.emit("SoundDetected", [[0, 0, 0.9, 0]])
            await env.wait_event(SilenceDetected)

        with_robot(standin, body)


def test_gaze_uses_the_person_of_the_gaze_events(standin: StandInRobot) -> None:
    async def body(env: Env) -> None:
        await env.wait_event(FaceFound)
        mem = standin.services.memory
        mem.store(f"PeoplePerception/Person/{PERSON_ID}/HeadAngles", [0.0, -0.5, 0.0])
        mem.emit("GazeAnalysis/PersonStopsLookingAtRobot", PERSON_ID)
        await env.wait_event(GazeSample, direction="up")
        mem.emit("GazeAnalysis/PersonStartsLookingAtRobot", PERSON_ID)
        await env.wait_event(GazeSample, direction="contact")

    with_robot(standin, body)

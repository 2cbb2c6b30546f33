"""The NAOqi backend's pure mappings: levels, tags, NAOqi value parsing, and the stand-in's inverse
mappings."""

from __future__ import annotations

import pytest

from framework.core.events import EMOTIONS, GAZE_DIRECTIONS
from framework.robots.naoqi import mapping
from simulator.standin.person import face_detected_value, face_scores_for, head_angles_for


def test_levels_to_naoqi_values() -> None:
    assert [mapping.volume_value(lv, 0.3, 0.9) for lv in ("low", "normal", "high")] == [0.5, 0.7, 0.9]
    assert mapping.volume_value("high", 0.3, 0.8) == 0.8  # the safety bound wins
    assert [mapping.speed_value(lv) for lv in ("low", "normal", "high")] == [78.6, 100.0, 121.4]
    assert [mapping.pitch_tag(lv) for lv in ("low", "normal", "high")] == [
        "\\vct=90\\",
        "\\vct=100\\",
        "\\vct=110\\",
    ]


def test_read_back_nearest_levels() -> None:
    assert [mapping.volume_level(v) for v in (0.45, 0.7, 1.0, 80)] == ["low", "normal", "high", "normal"]
    assert [mapping.speed_level(v) for v in (50, 100, 200)] == ["low", "normal", "high"]
    assert [mapping.pitch_level(v) for v in (0.0, 1.0, 1.3)] == ["normal", "normal", "high"]
    assert mapping.gesture_style_of_mode("random") == "vivid" and mapping.gesture_style_of_mode(0) == "calm"
    assert mapping.strategy_of_engagement("FullyEngaged") == "stare"


def test_face_detected_parsing() -> None:
    assert mapping.parse_face_detected(face_detected_value(12.5)) == [1]
    assert mapping.parse_face_detected([]) == []
    assert mapping.parse_face_detected("junk") == []


@pytest.mark.parametrize("direction", [d for d in GAZE_DIRECTIONS if d != "contact"])
def test_head_angles_round_trip(direction: str) -> None:
    assert mapping.gaze_direction(head_angles_for(direction, 0.2), 0.2) == direction


def test_frontal_head_without_looking_gives_no_sample() -> None:
    assert mapping.gaze_direction([0.05, -0.05, 0.0], 0.2) is None
    assert mapping.gaze_direction(None, 0.2) is None


@pytest.mark.parametrize("emotion", EMOTIONS)
def test_emotion_round_trip_and_unobservable(emotion: str) -> None:
    got = mapping.emotion_from_face(face_scores_for(emotion), 0.5)
    if emotion in mapping.UNOBSERVABLE_EMOTIONS:
        assert got is None  # fear / disgust: NAOqi has no such expression, nothing is invented
    else:
        assert got is not None and got[0] == emotion


def test_unobservable_emotions_are_fear_and_disgust() -> None:
    assert set(mapping.UNOBSERVABLE_EMOTIONS) == {"fear", "disgust"}


def test_mood_mapping() -> None:
    state = {
        "expressions": {
            "calm": [0.2, 1.0],
            "joy": [0.9, 0.8],
            "laughter": [1.0, 1.0],
            "excitement": [1.0, 1.0],
        }
    }
    assert mapping.emotion_from_mood(state, 0.5) == ("happy", 0.72)
    assert mapping.emotion_from_mood({"expressions": {"anger": [0.4, 0.5]}}, 0.5) is None
    assert mapping.emotion_from_mood("junk", 0.5) is None


@pytest.mark.parametrize(
    ("text", "question"),
    [
        ("what", True),
        ("<...> why <...>", True),
        ("can you repeat", True),
        ("is it okay", True),
        ("yes", False),
        ("thank you", False),
        ("I can do it", False),
        ("ok?", True),
        ("What I like is teamwork.", False),
        ("", False),
    ],
)
def test_question_detection(text: str, question: bool) -> None:
    assert mapping.is_question(mapping.strip_tags(text)) is question


@pytest.mark.parametrize(
    ("phrase", "questions"),
    [
        ("<...> what <...>", ["what"]),
        ("can you repeat", ["can you repeat"]),
        ("yes", []),
        (
            "My colleagues say I am calm. How big is the team? What is next?",
            ["How big is the team?", "What is next?"],
        ),
        ("What motivates me is a job done well.", []),  # a statement, though it opens like a question
        ("yes <...> why <...>", ["why"]),
        ("\\vct=110\\ Is it far?", ["Is it far?"]),
    ],
)
def test_questions_in_one_recognised_phrase(phrase: str, questions: list[str]) -> None:
    assert mapping.questions_in(phrase) == questions


def test_word_recognized_parsing() -> None:
    assert mapping.best_word(["<...> what <...>", 0.7, "yes", 0.1], 0.4) == ("what", 0.7)
    assert mapping.best_word(["yes", 0.2], 0.4) is None
    assert mapping.best_word([], 0.4) is None


def test_strip_tags() -> None:
    assert mapping.strip_tags("\\vct=110\\ Hello \\rspd=90\\there\\rst\\") == "Hello there"


@pytest.mark.parametrize(
    ("text", "spoken"),
    [
        ("Hello \\vol=100\\ ^run(animations/Stand/Gestures/Hey_1) \\rspd=400\\ done", "Hello done"),
        ("a \\rst\\ b \\VCT=200\\ c \\mrk=3\\", "a b c"),
        ("^start(animations/Stand/Gestures/Hey_1) hi ^wait(animations/Stand/Gestures/Hey_1)", "hi"),
        ("^mode(disabled) ok ^call(ALLeds.fadeRGB('FaceLeds', 'red', 1)) ^ pCall (x) y", "ok y"),
        ("an open ^run(animations/Stand/Gestures/Hey_1", "an open"),  # unclosed: still markup
        ("a lone \\vol=100 backslash, 2^3 caret", "a lone vol=100 backslash, 2 3 caret"),
        ("How are you today? Fine, thanks (really).", "How are you today? Fine, thanks (really)."),
    ],
)
def test_speakable_removes_naoqi_speech_markup_and_keeps_the_words(text: str, spoken: str) -> None:
    assert mapping.speakable(text) == spoken
    assert "\\" not in mapping.speakable(text) and "^" not in mapping.speakable(text)

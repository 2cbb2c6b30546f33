"""Pure mappings between the framework's vocabulary and NAOqi's values (no I/O, no ``qi``).

Expressive state -> NAOqi (see ``docs/pepper.md`` for the documented ranges):

* volume level -> ``ALTextToSpeech.setVolume(v)``, ``v = VOLUME_PERCENT[level] / 100`` clipped to
  the configured safety bounds (0.5 / 0.7 / 0.9 by default);
* speech-rate level -> ``ALTextToSpeech.setParameter("speed", s)``, relative speed in percent of
  the voice's default (documented range 50-400, default 100):
  ``s = 100 * SPEECH_RATE_WPM[level] / SPEECH_RATE_WPM["normal"]`` -> 79 / 100 / 121;
* pitch level -> the inline tag ``\\vct=p\\`` at the start of every utterance (range 50-200,
  default 100): ``p = 100 * PITCH_FACTOR[level]`` -> 90 / 100 / 110. Not ``pitchShift``: its
  documented range starts at 1.0, so it cannot lower the voice;
* gesture style -> ALAnimatedSpeech body-language mode: calm = ``disabled`` (only explicit
  gestures), normal = ``contextual``, vivid = ``random`` (body-language animations throughout);
* gaze strategy -> ALBasicAwareness engagement mode: stare = ``FullyEngaged``, human =
  ``SemiEngaged`` (plus timed aversions by the backend), random = ``Unengaged`` (plus random head
  directions by the backend).

Read-back maps the robot's values to the nearest level (ties go to ``normal``).

Text to speak -> :func:`speakable`: NAOqi reads markup in the text itself, so the words of a
script or an operator would otherwise control the robot: ``\\vol=100\\`` (the TTS engine's
tags, ``\\tag=value\\`` and ``\\rst\\``: volume, speed, voice shaping, pauses, ...) would get
past the volume limit, and ALAnimatedSpeech's annotations ``^start(...)``, ``^run(...)``,
``^wait(...)``, ``^mode(...)``, ``^call(...)``, ... would start behaviours. The backend removes
them from the text before it adds its own tags; the other words are kept.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from framework.core.events import EMOTIONS
from framework.interaction.expressive_state import LEVELS, PITCH_FACTOR, SPEECH_RATE_WPM, VOLUME_PERCENT

BODY_LANGUAGE_MODE: dict[str, str] = {"calm": "disabled", "normal": "contextual", "vivid": "random"}
#: ALAnimatedSpeech.getBodyLanguageMode() integers (BodyLanguageMode enum order).
BODY_LANGUAGE_MODE_INT: dict[int, str] = {0: "disabled", 1: "random", 2: "contextual"}
ENGAGEMENT_MODE: dict[str, str] = {"stare": "FullyEngaged", "human": "SemiEngaged", "random": "Unengaged"}
TRACKING_MODE = "Head"

#: ALFaceCharacteristics ``ExpressionProperties`` order -> framework emotion.
FACE_EXPRESSIONS: tuple[tuple[str, str], ...] = (
    ("neutral", "neutral"),
    ("happy", "happy"),
    ("surprised", "surprise"),
    ("angry", "angry"),
    ("sad", "sad"),
)
#: ALMood ``currentPersonState()["expressions"]`` key -> framework emotion (laughter and
#: excitement have no class: they are not emotions of the 7-class set).
MOOD_EXPRESSIONS: dict[str, str] = {
    "calm": "neutral",
    "joy": "happy",
    "surprise": "surprise",
    "anger": "angry",
    "sorrow": "sad",
}
#: The framework emotions NAOqi never reports.
UNOBSERVABLE_EMOTIONS: tuple[str, ...] = tuple(
    e for e in EMOTIONS if e not in {m for _, m in FACE_EXPRESSIONS}
)

WH_WORDS = frozenset({"what", "why", "how", "when", "where", "who", "whom", "whose", "which"})
AUX_OPENERS = frozenset(
    {
        "can",
        "could",
        "would",
        "will",
        "do",
        "does",
        "did",
        "is",
        "are",
        "was",
        "were",
        "may",
        "shall",
        "should",
        "have",
        "has",
    }
)
_SPOT_RE = re.compile(r"<\.\.\.>")
_TAG_RE = re.compile(r"\\[a-z]+(?:=[^\\]*)?\\")
#: One sentence: text up to (and with) its end punctuation.
_SENTENCE_RE = re.compile(r"[^.!?]+[.!?]*")


def volume_value(level: str, min_volume: float, max_volume: float) -> float:
    """``ALTextToSpeech.setVolume`` argument (0..1) for a volume level, within the bounds."""
    return round(min(max_volume, max(min_volume, VOLUME_PERCENT[level] / 100.0)), 3)


def speed_value(level: str) -> float:
    """``ALTextToSpeech.setParameter("speed", v)`` argument (percent) for a speech-rate level."""
    return round(100.0 * SPEECH_RATE_WPM[level] / SPEECH_RATE_WPM["normal"], 1)


def pitch_tag(level: str) -> str:
    """The ``\\vct=\\`` tag prefix for a pitch level."""
    return f"\\vct={round(100 * PITCH_FACTOR[level])}\\"


def nearest_level(value: float, table: dict[str, float]) -> str:
    """The level whose value is nearest to ``value`` (ties: ``normal``)."""
    best = min(LEVELS, key=lambda lv: (abs(table[lv] - value), lv != "normal"))
    return best


def volume_level(volume: float) -> str:
    """Level of a ``getVolume()`` value; 0..1 (or 0..100, which some releases return)."""
    v = float(volume)
    if v > 1.0:
        v /= 100.0
    return nearest_level(v * 100.0, {k: float(p) for k, p in VOLUME_PERCENT.items()})


def speed_level(speed: float) -> str:
    return nearest_level(float(speed), {k: speed_value(k) for k in LEVELS})


def pitch_level(pitch_shift: float) -> str:
    """Level of ``getParameter("pitchShift")`` (0 = effect off = normal pitch)."""
    p = float(pitch_shift)
    if p <= 0.0:
        return "normal"
    return nearest_level(p, {k: float(v) for k, v in PITCH_FACTOR.items()})


def gesture_style_of_mode(mode: Any) -> str:
    """Gesture style of a body-language mode (name or ``getBodyLanguageMode()`` integer)."""
    name = BODY_LANGUAGE_MODE_INT.get(mode, "contextual") if isinstance(mode, int) else str(mode).lower()
    for style, m in BODY_LANGUAGE_MODE.items():
        if m == name:
            return style
    return "normal"


def strategy_of_engagement(mode: str) -> str:
    for strategy, m in ENGAGEMENT_MODE.items():
        if m == mode:
            return strategy
    return "human"


#: A TTS tag: anything between two backslashes (the engine ignores tags it does not know, so
#: every such span is markup to it, never words).
_ANY_TAG_RE = re.compile(r"\\[^\\]*\\")
#: An ALAnimatedSpeech annotation: ``^name(arguments)`` (arguments with one level of
#: parentheses, as ``^call(ALLeds.fadeRGB(...))``; an unclosed one runs to the end).
_ANNOTATION_RE = re.compile(r"\^\s*[A-Za-z_]\w*\s*\((?:[^()]|\([^()]*\)?)*\)?")


def speakable(text: str) -> str:
    """``text`` with NAOqi's speech markup neutralised (see the module docs): TTS tags
    (``\\vol=100\\``) and animated-speech annotations (``^run(...)``) removed, and any lone
    backslash or caret left over dropped; the words and their order are kept."""
    text = _ANNOTATION_RE.sub(" ", _ANY_TAG_RE.sub(" ", text))
    return " ".join(text.replace("\\", " ").replace("^", " ").split())


def strip_tags(text: str) -> str:
    """``text`` without TTS tags (``\\vct=110\\``) and word-spotting markers (``<...>``)."""
    return " ".join(_SPOT_RE.sub(" ", _TAG_RE.sub(" ", text)).split())


def best_word(value: Any, min_confidence: float) -> tuple[str, float] | None:
    """The best hypothesis of a ``WordRecognized`` value ``[phrase, conf, phrase, conf, ...]``."""
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) < 2:
        return None
    phrase, conf = value[0], value[1]
    if not isinstance(phrase, str) or not isinstance(conf, int | float):
        return None
    text = strip_tags(phrase)
    if not text or float(conf) < min_confidence:
        return None
    return text, float(conf)


def is_question(text: str) -> bool:
    """A recognised sentence is a question: it ends with '?'; or, without end punctuation (a
    spotted word, an ASR that does not punctuate), it starts with a wh-word or with an auxiliary
    followed by a pronoun ("can you", "is it", ...). One ending with '.' or '!' is a statement
    ("What I like is ...")."""
    t = text.strip().lower()
    if not t:
        return False
    if t.endswith("?"):
        return True
    if t.endswith((".", "!")):
        return False
    words = re.findall(r"[a-z']+", t)
    if not words:
        return False
    if words[0] in WH_WORDS:
        return True
    return (
        words[0] in AUX_OPENERS
        and len(words) >= 2
        and words[1] in {"you", "i", "it", "we", "they", "he", "she", "there", "this"}
    )


def questions_in(phrase: str) -> list[str]:
    """The questions of one recognised phrase (a ``WordRecognized`` hypothesis), in order.

    One phrase is one recognition, so one utterance: it may hold several spotted words (each
    between ``<...>`` markers) or, from a recogniser that punctuates, several sentences. Each is
    judged by :func:`is_question` on its own, so an utterance with two questions gives two.
    """
    out: list[str] = []
    for part in _SPOT_RE.split(_TAG_RE.sub(" ", phrase)):
        for sentence in _SENTENCE_RE.findall(part):
            text = " ".join(sentence.split())
            if is_question(text):
                out.append(text)
    return out


def parse_face_detected(value: Any) -> list[int]:
    """Face ids in a ``FaceDetected`` value; ``[]`` when NAOqi reports no face.

    Layout (ALFaceDetection): ``[TimeStamp, [FaceInfo_0, ..., FaceInfo_N-1, Time_Filtered_Reco_Info],
    CameraPose_InTorsoFrame, CameraPose_InRobotFrame, Camera_Id]`` with ``FaceInfo = [ShapeInfo,
    ExtraInfo]``, ``ShapeInfo = [0, alpha, beta, sizeX, sizeY]`` and ``ExtraInfo[0] = faceID``.
    """
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) < 2:
        return []
    infos = value[1]
    if not isinstance(infos, Sequence) or isinstance(infos, str):
        return []
    ids: list[int] = []
    for info in list(infos)[:-1] if len(infos) > 1 else list(infos):
        try:
            extra = info[1]
            ids.append(int(extra[0]))
        except (TypeError, IndexError, ValueError):
            continue
    return ids


def gaze_direction(head_angles: Any, threshold: float) -> str | None:
    """Framework gaze direction of a non-contact ``HeadAngles`` value ``[yaw, pitch, roll]``.

    NAOqi gives the head angles of the person (radians, the robot's camera frame); the classes
    are those of :func:`framework.perception.gaze.classify`: beyond ``threshold`` on one axis ->
    left/right/up/down, on both -> diagonal, within -> None (not classifiable: the person does not
    look at the robot, by ALGazeAnalysis, yet the head is frontal; no sample is invented).
    Sign convention (to verify on the robot): yaw > 0 = the person's head turned towards the
    image's left, pitch > 0 = looking down.
    """
    if not isinstance(head_angles, Sequence) or isinstance(head_angles, str) or len(head_angles) < 2:
        return None
    try:
        yaw, pitch = float(head_angles[0]), float(head_angles[1])
    except (TypeError, ValueError):
        return None
    horizontal = abs(yaw) >= threshold
    vertical = abs(pitch) >= threshold
    if horizontal and vertical:
        return "diagonal"
    if horizontal:
        return "left" if yaw > 0 else "right"
    if vertical:
        return "down" if pitch > 0 else "up"
    return None


def emotion_from_face(scores: Any, min_confidence: float) -> tuple[str, float] | None:
    """(emotion, confidence) of an ``ExpressionProperties`` value, or None when unsure.

    The value holds the scores of NAOqi's five expressions ``[neutral, happy, surprised, angry,
    sad]`` (0..1). The best one must reach ``min_confidence``; fear and disgust cannot come out.
    """
    if not isinstance(scores, Sequence) or isinstance(scores, str) or len(scores) < len(FACE_EXPRESSIONS):
        return None
    try:
        vals = [float(s) for s in list(scores)[: len(FACE_EXPRESSIONS)]]
    except (TypeError, ValueError):
        return None
    i = max(range(len(vals)), key=lambda k: vals[k])
    if vals[i] < min_confidence:
        return None
    return FACE_EXPRESSIONS[i][1], round(vals[i], 4)


def emotion_from_mood(state: Any, min_confidence: float) -> tuple[str, float] | None:
    """(emotion, confidence) of an ``ALMood.currentPersonState()`` value, or None when unsure.

    ``state["expressions"]`` maps calm/anger/joy/sorrow/laughter/excitement/surprise to
    ``[value, confidence]``; the mapped expression with the highest ``value * confidence`` must
    reach ``min_confidence``.
    """
    if not isinstance(state, dict):
        return None
    exprs = state.get("expressions")
    if not isinstance(exprs, dict):
        return None
    best: tuple[str, float] | None = None
    for key, emotion in MOOD_EXPRESSIONS.items():
        pair = exprs.get(key)
        try:
            value, conf = float(pair[0]), float(pair[1])  # type: ignore[index]
        except (TypeError, IndexError, ValueError):
            continue
        score = value * conf
        if best is None or score > best[1]:
            best = (emotion, round(score, 4))
    if best is None or best[1] < min_confidence:
        return None
    return best

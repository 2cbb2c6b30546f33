"""Pluggable perception models: emotion recognition and question detection.

The paper recognises emotions from the face with a DNN and detects the user's questions from
audio (spectrogram -> DNN). Neither model ships with this project; these interfaces say what a
model must provide, and the registries make it selectable by name (``hri perceive --emotion
NAME``), exactly like actions and decision modules:

* :class:`EmotionRecognizer` - ``recognize(face_bgr)`` gets the face crop (BGR ``uint8``) and
  returns an :class:`EmotionEstimate` (one of :data:`framework.core.events.EMOTIONS` and a
  confidence) or None when unsure; the pipeline publishes it as an
  :class:`~framework.core.events.EmotionSample`.
* :class:`QuestionDetector` - ``detect(samples, sample_rate)`` gets mono audio (float32 in
  -1..1) of one utterance and returns a :class:`QuestionEstimate`; a microphone front end
  publishes :class:`~framework.core.events.QuestionDetected` when ``is_question``.

Register your own with ``@register_emotion_recognizer`` / ``@register_question_detector`` in a
module you load with ``--actions MODULE`` or declare under the entry-point groups
``adaptive_hri.emotion_recognizers`` / ``adaptive_hri.question_detectors``. Construction must be
cheap; load weights in :meth:`setup`. ``docs/perception.md`` shows a complete recogniser around
an ONNX model run with OpenCV's DNN module.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from framework.core.errors import ConfigError
from framework.core.events import EMOTIONS
from framework.core.registry import Plugin, Registry

EMOTION_RECOGNIZERS_GROUP = "adaptive_hri.emotion_recognizers"
QUESTION_DETECTORS_GROUP = "adaptive_hri.question_detectors"


@dataclass(frozen=True)
class EmotionEstimate:
    emotion: str
    confidence: float = 1.0

    def __post_init__(self) -> None:
        if self.emotion not in EMOTIONS:
            raise ValueError(f"emotion {self.emotion!r} is not one of {', '.join(EMOTIONS)}")
        if not 0.0 <= self.confidence <= 1.0:
            raise ValueError("confidence must be in 0..1")


@dataclass(frozen=True)
class QuestionEstimate:
    is_question: bool
    confidence: float = 1.0
    text: str = ""


class EmotionRecognizer(Plugin, ABC):
    """Recognises the emotion on a face crop (see module docs)."""

    def setup(self) -> None:  # noqa: B027 - optional hook
        """Load the model (called once before the first frame)."""

    @abstractmethod
    def recognize(self, face_bgr: np.ndarray) -> EmotionEstimate | None:
        """The emotion on ``face_bgr`` (H x W x 3 uint8), or None when unsure."""


class QuestionDetector(Plugin, ABC):
    """Tells whether an utterance is a question (see module docs)."""

    def setup(self) -> None:  # noqa: B027 - optional hook
        """Load the model."""

    @abstractmethod
    def detect(self, samples: np.ndarray, sample_rate: int) -> QuestionEstimate:
        """Is the utterance in ``samples`` (mono float32, -1..1) a question?"""


EMOTION_RECOGNIZERS: Registry[Callable[..., EmotionRecognizer]] = Registry(
    "emotion recognizer", EMOTION_RECOGNIZERS_GROUP
)
QUESTION_DETECTORS: Registry[Callable[..., QuestionDetector]] = Registry(
    "question detector", QUESTION_DETECTORS_GROUP
)

ER = TypeVar("ER", bound=type[EmotionRecognizer])
QD = TypeVar("QD", bound=type[QuestionDetector])


def register_emotion_recognizer(cls: ER) -> ER:
    return EMOTION_RECOGNIZERS.register_class(cls)


def register_question_detector(cls: QD) -> QD:
    return QUESTION_DETECTORS.register_class(cls)


@register_emotion_recognizer
class NeutralEmotion(EmotionRecognizer):
    """Placeholder that reports ``neutral`` for every face (no model): keeps the emotion
    features defined when no recogniser is installed."""

    name = "neutral"

    def recognize(self, face_bgr: np.ndarray) -> EmotionEstimate | None:
        return EmotionEstimate("neutral", 0.0)


@register_question_detector
class EnergyContourQuestion(QuestionDetector):
    """A crude baseline (no model): an utterance whose loudness rises over its last 30 %
    compared with the middle is taken as a question (rising intonation correlates with it).
    Replace it with a trained detector for real use."""

    name = "rising-energy"

    def detect(self, samples: np.ndarray, sample_rate: int) -> QuestionEstimate:
        x = np.asarray(samples, dtype=np.float32).reshape(-1)
        if x.size < sample_rate // 4:
            return QuestionEstimate(False, 0.0)
        n = x.size
        mid = x[int(n * 0.3) : int(n * 0.7)]
        end = x[int(n * 0.7) :]
        e_mid = float(np.sqrt(np.mean(mid * mid)) + 1e-9)
        e_end = float(np.sqrt(np.mean(end * end)) + 1e-9)
        ratio = e_end / e_mid
        return QuestionEstimate(ratio > 1.2, float(min(1.0, max(0.0, (ratio - 1.0)))))


def make_emotion_recognizer(name: str) -> EmotionRecognizer:
    rec = EMOTION_RECOGNIZERS.get(name)()
    if not isinstance(rec, EmotionRecognizer):
        raise ConfigError(f"emotion recognizer {name!r} did not build an EmotionRecognizer")
    return rec

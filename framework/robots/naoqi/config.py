"""The NAOqi backend's settings, with the defaults a lab session starts from.

Every value is documented where it is used (``docs/pepper.md`` has the reasons); the defaults
match the simulator where the simulator has a number (gaze 2 Hz, emotion 1 Hz, 2 s of silence
ending an answer), so a run on the robot produces rounds comparable with the simulated ones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

#: Services the backend calls, by purpose. All are required unless listed in ``optional_services``.
SPEECH_SERVICES: tuple[str, ...] = ("ALTextToSpeech", "ALAnimatedSpeech", "ALAnimationPlayer")
MOTION_SERVICES: tuple[str, ...] = (
    "ALMotion",
    "ALBasicAwareness",
    "ALTracker",
    "ALBackgroundMovement",
    "ALListeningMovement",
)
PERCEPTION_SERVICES: tuple[str, ...] = (
    "ALMemory",
    "ALFaceDetection",
    "ALGazeAnalysis",
    "ALFaceCharacteristics",
    "ALMood",
    "ALSpeechRecognition",
    "ALSoundDetection",
)
OTHER_SERVICES: tuple[str, ...] = ("ALAudioDevice",)
ALL_SERVICES: tuple[str, ...] = SPEECH_SERVICES + MOTION_SERVICES + PERCEPTION_SERVICES + OTHER_SERVICES

#: What each service is needed for (named in ServiceMissing messages).
SERVICE_PURPOSE: dict[str, str] = {
    "ALTextToSpeech": "speech, volume, speed",
    "ALAnimatedSpeech": "speech with gestures (gesture styles)",
    "ALAnimationPlayer": "gestures",
    "ALMotion": "head movements, breathing (movements on/off)",
    "ALBasicAwareness": "robot gaze on/off and gaze strategies",
    "ALTracker": "stopping face tracking when gaze is off",
    "ALBackgroundMovement": "movements on/off",
    "ALListeningMovement": "movements on/off",
    "ALMemory": "all perception events",
    "ALFaceDetection": "face found/lost",
    "ALGazeAnalysis": "gaze samples",
    "ALFaceCharacteristics": "emotion samples",
    "ALMood": "emotion samples (fallback source)",
    "ALSpeechRecognition": "user speech started/ended and question detection",
    "ALSoundDetection": "silence detection (sound activity)",
    "ALAudioDevice": "reading the system volume at start",
}

#: Default gesture table: gesture name -> (calm, normal, vivid) animation of Pepper's standard
#: library (``animations/Stand/...``, see ALAnimationPlayer "advanced" pages). Names not in the
#: table are played with ``ALAnimationPlayer.runTag(name)``.
DEFAULT_GESTURES: dict[str, tuple[str, str, str]] = {
    "wave": (
        "animations/Stand/Gestures/Hey_6",
        "animations/Stand/Gestures/Hey_1",
        "animations/Stand/Gestures/Hey_1",
    ),
    "bow": ("animations/Stand/Gestures/BowShort_1",) * 3,
    "nod": (
        "animations/Stand/Gestures/Yes_1",
        "animations/Stand/Gestures/Yes_2",
        "animations/Stand/Gestures/Yes_3",
    ),
    "explain": (
        "animations/Stand/Gestures/Explain_1",
        "animations/Stand/Gestures/Explain_5",
        "animations/Stand/Gestures/Explain_10",
    ),
    "point_forward": (
        "animations/Stand/Gestures/You_1",
        "animations/Stand/Gestures/You_4",
        "animations/Stand/Gestures/You_4",
    ),
    "applause": (
        "animations/Stand/Gestures/Enthusiastic_4",
        "animations/Stand/Gestures/Enthusiastic_4",
        "animations/Stand/Gestures/Enthusiastic_5",
    ),
}

#: Phrases ALSpeechRecognition spots (word spotting on). The backend needs speech start/end
#: (``SpeechDetected``) more than words; the vocabulary gives short answers and question
#: openers so that ``WordRecognized`` can flag the user's questions.
DEFAULT_VOCABULARY: tuple[str, ...] = (
    "yes",
    "no",
    "okay",
    "thank you",
    "sorry",
    "what",
    "why",
    "how",
    "when",
    "where",
    "who",
    "which",
    "can you",
    "could you",
    "do you",
    "is it",
    "are you",
    "repeat",
    "pardon",
)


@dataclass(frozen=True)
class NaoqiConfig:
    """Settings of :class:`~framework.robots.naoqi.robot.NaoqiRobot` (all optional)."""

    robot_id: str = "pepper"
    #: Perception source name in topics (``perception/naoqi/...``).
    source: str = "naoqi"
    #: Name the backend subscribes to extractors with (visible in the robot's logs).
    subscriber_name: str = "adaptive_hri"
    #: ``ALTextToSpeech.setLanguage`` at start (None: keep the robot's language).
    language: str | None = "English"

    # --- time bounds (wall seconds: a hanging robot is a real-time problem)
    connect_timeout_s: float = 10.0
    call_timeout_s: float = 5.0
    #: ``say`` may take as long as the speech: bound = factor * estimate + margin.
    say_timeout_factor: float = 3.0
    say_timeout_margin_s: float = 10.0
    gesture_timeout_s: float = 30.0

    # --- safety
    #: Highest ``ALTextToSpeech.setVolume`` value the backend ever sends (0..1).
    max_volume: float = 0.9
    #: Lowest one (so "quieter" never makes the robot inaudible).
    min_volume: float = 0.3
    #: Restore the volume, speed, body-language mode, awareness and breathing read at start.
    restore_on_shutdown: bool = True

    # --- speech
    animated_speech: bool = True
    #: Tell the robot side (and a stand-in) that a question was asked / a talk started / an
    #: adaptive action was applied, with ALMemory events ``AdaptiveHRI/...``.
    announce_events: bool = True

    # --- perception
    gaze_rate_hz: float = 2.0
    emotion_rate_hz: float = 1.0
    #: ``face_characteristics`` (ALFaceCharacteristics expression scores, face-based like the
    #: paper's recogniser) or ``mood`` (ALMood.currentPersonState expressions).
    emotion_source: str = "face_characteristics"
    emotion_min_confidence: float = 0.5
    #: Head yaw/pitch (radians) beyond which a non-contact gaze is left/right/up/down.
    gaze_angle_threshold: float = 0.2
    #: Silence after the user's speech that ends the answer (SilenceDetected.duration).
    silence_s: float = 2.0
    #: Seconds without a ``FaceDetected`` event before the face counts as lost (None: only the
    #: empty ``FaceDetected`` value that NAOqi raises when the face disappears).
    face_lost_after_s: float | None = 3.0
    asr_vocabulary: tuple[str, ...] = DEFAULT_VOCABULARY
    asr_word_spotting: bool = True
    asr_min_confidence: float = 0.4
    #: Clock seconds after the end of an utterance during which ``WordRecognized`` still counts
    #: for its text (the ASR result arrives after the speech; must be < ``silence_s``).
    asr_grace_s: float = 0.5
    use_sound_detection: bool = True

    # --- motion and gaze
    head_speed: float = 0.1
    #: Human-like gaze: contact for a uniform [a, b] seconds, then an aversion of [c, d] seconds.
    human_contact_s: tuple[float, float] = (3.0, 6.0)
    human_aversion_s: tuple[float, float] = (0.8, 2.0)
    #: Random gaze: a new random head direction every [a, b] seconds.
    random_interval_s: tuple[float, float] = (1.0, 3.0)
    gaze_seed: int = 0

    gestures: dict[str, tuple[str, str, str]] = field(default_factory=lambda: dict(DEFAULT_GESTURES))
    #: Services that may be missing (their features are then off, with a warning).
    optional_services: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        if not 0.0 < self.min_volume <= self.max_volume <= 1.0:
            raise ValueError(
                f"options 'min_volume' and 'max_volume' must satisfy 0 < min_volume <= "
                f"max_volume <= 1 (got {self.min_volume!r} and {self.max_volume!r})"
            )
        if self.emotion_source not in ("face_characteristics", "mood"):
            raise ValueError(
                f"option 'emotion_source' must be 'face_characteristics' or 'mood' "
                f"(got {self.emotion_source!r})"
            )
        if not 0.0 <= self.asr_grace_s < self.silence_s:
            raise ValueError("option 'asr_grace_s' must be in [0, silence_s)")
        for name in (
            "gaze_rate_hz",
            "emotion_rate_hz",
            "silence_s",
            "call_timeout_s",
            "connect_timeout_s",
            "say_timeout_factor",
            "gesture_timeout_s",
            "head_speed",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"option {name!r} must be positive (got {getattr(self, name)!r})")
        if not self.head_speed <= 1.0:
            raise ValueError(
                f"option 'head_speed' is a fraction of the maximum speed, 0..1 (got {self.head_speed!r})"
            )
        for name in ("human_contact_s", "human_aversion_s", "random_interval_s"):
            pair = getattr(self, name)
            if len(pair) != 2 or not 0.0 < pair[0] <= pair[1]:
                raise ValueError(
                    f"option {name!r} must be [a, b] seconds with 0 < a <= b (got {list(pair)!r})"
                )
        unknown = set(self.optional_services) - set(ALL_SERVICES)
        if unknown:
            raise ValueError(
                f"option 'optional_services': not a service the backend uses: {', '.join(sorted(unknown))}"
            )

    @classmethod
    def option_defaults(cls) -> dict[str, Any]:
        """Every setting with its default (the options of the ``naoqi`` robot backends)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
        return out

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> NaoqiConfig:
        """A config from option values as they come from the command line (JSON: lists for
        tuples and sets); a bad value raises :class:`ValueError` naming the option."""
        defaults = cls.option_defaults()
        values: dict[str, Any] = {}
        for name, value in options.items():
            default = defaults.get(name)
            if isinstance(default, tuple) and isinstance(value, list | tuple):
                value = tuple(value)
            elif isinstance(default, frozenset):
                value = frozenset([value] if isinstance(value, str) else value)
            elif name == "gestures" and isinstance(value, dict):
                value = {str(k): tuple(v) for k, v in value.items()}
                if any(len(v) != 3 for v in value.values()):
                    raise ValueError("option 'gestures' maps each name to 3 animations (calm, normal, vivid)")
            values[name] = value
        return cls(**values)

    def required_services(self) -> tuple[str, ...]:
        """The services that must exist on the robot for this configuration."""
        unused = set(self.optional_services)
        if not self.animated_speech:
            unused.add("ALAnimatedSpeech")
        unused.add("ALMood" if self.emotion_source == "face_characteristics" else "ALFaceCharacteristics")
        if not self.use_sound_detection:
            unused.add("ALSoundDetection")
        return tuple(s for s in ALL_SERVICES if s not in unused)

    def used_services(self) -> tuple[str, ...]:
        """The services this configuration calls when they exist (required or optional)."""
        unused = {"ALMood" if self.emotion_source == "face_characteristics" else "ALFaceCharacteristics"}
        if not self.animated_speech:
            unused.add("ALAnimatedSpeech")
        if not self.use_sound_detection:
            unused.add("ALSoundDetection")
        return tuple(s for s in ALL_SERVICES if s not in unused)

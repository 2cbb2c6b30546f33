"""Personas: the simulated user's parameters, as versioned YAML data files.

A persona (``simulator/personas/<name>.yaml``) describes a population of people: how much they
talk (talkativeness, answer length, question rate), their base emotion distribution, their gaze
behaviour, which robot expressive state they prefer and how strongly, and noise levels. Files
are loaded with :func:`framework.core.yaml_source.load_yaml` and validated with a JSON Schema; every
problem is reported as ``FILE:LINE:COL: message`` (:class:`~framework.core.errors.ValidationError`).

**Comfort** (:meth:`Persona.comfort`, -1..1) is declarative: each preference is either a
preferred ``level`` (linear in the ordinal distance: one step off is half as bad) or an explicit
score per level (``values``, -1..1, which may be non-monotone, e.g. "quiet or loud, not in
between"), weighted by its ``strength``; optional ``interactions`` add a score when several
attributes are at given levels together (e.g. vivid gestures liked only with fast speech), so
comfort need not be additive; ``reaction.change_penalty`` makes a person dislike changes of the
robot's state (mood lost in every round that follows a change). These make looking ahead
matter: a state two changes away can be better than every state one change away.

An **individual** is one person sampled around the persona: :meth:`Persona.sample_individual`
changes one or two preferences (e.g. a talkative person who dislikes vivid gestures) and
jitters preference strengths and talkativeness, seeded, so personalisation experiments have
someone who differs from the base population.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from framework.core.errors import ConfigError, Problem, ValidationError
from framework.core.events import EMOTIONS, GAZE_DIRECTIONS
from framework.core.yaml_source import load_yaml, yaml_number_hint
from framework.interaction.expressive_state import GESTURE_STYLES, LEVELS, ExpressiveState

PERSONA_DIR = Path(__file__).resolve().parent.parent / "personas"
#: The default bank of what a simulated user says (a persona may bring its own, ``phrases:``).
PHRASES_FILE = Path(__file__).resolve().parent.parent / "phrases.yaml"
PERSONA_SCHEMA_VERSION = 1
#: Strength of a flipped preference, relative to the persona's strongest one (see
#: :meth:`Persona.sample_individual`); ``individuals.flip_strength`` overrides it.
DEFAULT_FLIP_STRENGTH = 2.0

#: Preference attributes: name -> the ordered levels (an ordinal scale: one step off is half as bad).
PREFERENCE_LEVELS: dict[str, tuple[str, ...]] = {
    "volume": LEVELS,
    "speech_rate": LEVELS,
    "pitch": LEVELS,
    "gesture": GESTURE_STYLES,
    "movements": ("off", "on"),
    "gaze": ("off", "on"),
}


def _num(lo: float, hi: float, *, exclusive_lo: bool = False) -> dict[str, Any]:
    """A number in [lo, hi] (``(lo, hi]`` with ``exclusive_lo``)."""
    low = {"exclusiveMinimum": lo} if exclusive_lo else {"minimum": lo}
    return {"type": "number", **low, "maximum": hi}


def _int(lo: int, hi: int) -> dict[str, Any]:
    return {"type": "integer", "minimum": lo, "maximum": hi}


# The documented ranges of every persona number (docs/simulator.md, "Persona ranges"): wide enough
# for any plausible person, narrow enough that one round stays small (at most ~35,000 events) and
# a run always ends; the schema rejects anything outside, and non-finite numbers (.nan, .inf).
_num01 = _num(0, 1)
_score = _num(-1, 1)
_strength = _num(0, 100)
_gain = _num(0, 10)
_rate_hz = _num(0.1, 20)
_sd = _num(0, 5)
_seconds = _num(0, 10)
_range = {"type": "array", "items": _seconds, "minItems": 2, "maxItems": 2}
_texts = {
    "type": "array",
    "items": {"type": "string", "minLength": 1, "maxLength": 500},
    "minItems": 1,
    "maxItems": 1000,
}
PHRASES_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {"answers": _texts, "questions": _texts},
    "additionalProperties": False,
    "required": ["answers", "questions"],
}
#: At most this many ``interactions`` in a persona.
MAX_INTERACTIONS = 32


def _dist(keys: tuple[str, ...]) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": {k: _num01 for k in keys},
        "additionalProperties": False,
        "required": list(keys),
    }


def _obj(props: dict[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": props,
        "additionalProperties": False,
        "required": list(props) if required is None else required,
    }


PERSONA_SCHEMA: dict[str, Any] = _obj(
    {
        "version": {"const": PERSONA_SCHEMA_VERSION},
        "name": {"type": "string", "pattern": "^[a-z][a-z0-9_]*$", "maxLength": 64},
        "description": {"type": "string", "maxLength": 4000},
        "talkativeness": _num01,
        "speech": _obj(
            {
                "mean_s": _num(0, 300, exclusive_lo=True),
                "sigma": _num(0, 2),
                "utterances": {"type": "array", "items": _int(1, 20), "minItems": 2, "maxItems": 2},
                "pause_s": _range,
                "latency_s": _range,
                "silence_s": _num(0.2, 10),
            }
        ),
        "question_rate": _num(0, 1),
        "emotions": _obj(
            {"rate_hz": _rate_hz, "base": _dist(EMOTIONS), "valence_gain": _gain, "carry_over": _num01}
        ),
        "gaze": _obj(
            {
                "rate_hz": _rate_hz,
                "contact": _num01,
                "persistence": _num01,
                "aversion": _dist(GAZE_DIRECTIONS[1:]),
                "stare_penalty": _num01,
                "random_penalty": _num01,
                "gaze_off_penalty": _num01,
                "valence_gain": _gain,
            }
        ),
        "preferences": _obj(
            {
                k: _obj(
                    {
                        "level": {"enum": list(v)},
                        "strength": _strength,
                        "values": _obj({lv: _score for lv in v}),
                    },
                    required=["strength"],
                )
                for k, v in PREFERENCE_LEVELS.items()
            }
        ),
        "interactions": {
            "type": "array",
            "maxItems": MAX_INTERACTIONS,
            "items": _obj(
                {
                    "when": {
                        "type": "object",
                        "properties": {k: {"enum": list(v)} for k, v in PREFERENCE_LEVELS.items()},
                        "additionalProperties": False,
                        "minProperties": 2,
                    },
                    "score": _score,
                    "strength": _strength,
                    "description": {"type": "string", "maxLength": 500},
                },
                required=["when", "strength"],
            ),
        },
        "reaction": _obj(
            {
                "comfort_gain": _gain,
                "mood_base": _num(-5, 5),
                "idle_penalty": _num(0, 5),
                "change_penalty": _num(0, 5),
            },
            required=["comfort_gain", "mood_base", "idle_penalty"],
        ),
        "noise": _obj(
            {"mood_sd": _sd, "emotion_confusion": _num01, "gaze_confusion": _num01, "face_lost_rate": _num01}
        ),
        "individuals": _obj(
            {
                "flips": {
                    "type": "array",
                    "items": _int(0, len(PREFERENCE_LEVELS)),
                    "minItems": 2,
                    "maxItems": 2,
                },
                "strength_sd": _num(0, 2),
                "talkativeness_sd": _num01,
                "flip_strength": _strength,
            },
            required=["flips", "strength_sd", "talkativeness_sd"],
        ),
        "phrases": PHRASES_SCHEMA,
    },
    required=[
        "version",
        "name",
        "talkativeness",
        "speech",
        "question_rate",
        "emotions",
        "gaze",
        "preferences",
        "reaction",
        "noise",
        "individuals",
    ],
)


def _phrases(d: Mapping[str, Any]) -> dict[str, tuple[str, ...]]:
    return {"answers": tuple(d["answers"]), "questions": tuple(d["questions"])}


@lru_cache(maxsize=1)
def default_phrases() -> dict[str, tuple[str, ...]]:
    """The default bank of answers and questions (``simulator/phrases.yaml``, validated)."""
    loaded = load_yaml(PHRASES_FILE)
    data = loaded.data if isinstance(loaded.data, dict) else {}
    problems = _schema_problems(
        loaded,
        {
            **PHRASES_SCHEMA,
            "properties": {**PHRASES_SCHEMA["properties"], "version": {"const": 1}},
            "required": ["version", "answers", "questions"],
        },
    )
    if problems:
        raise ValidationError(problems)
    return _phrases(data)


@dataclass(frozen=True)
class Preference:
    """One attribute's preference: the preferred ``level`` and how much it matters; with
    ``values`` an explicit score per level (-1..1; ``level`` is then the best-scored one)."""

    level: str
    strength: float
    values: Mapping[str, float] | None = None

    def score(self, attr: str, level: str) -> float:
        """-1..1: how much the person likes ``level`` of ``attr``."""
        if self.values is not None:
            return float(self.values[level])
        levels = PREFERENCE_LEVELS[attr]
        d = abs(levels.index(level) - levels.index(self.level))
        return 1.0 - 2.0 * d / (len(levels) - 1)


@dataclass(frozen=True)
class Interaction:
    """A score (-1..1, weighted by ``strength``) that holds when every attribute in ``when`` is
    at its level: comfort beyond the sum of single preferences."""

    when: Mapping[str, str]
    score: float
    strength: float
    description: str = ""


@dataclass(frozen=True)
class Persona:
    """A validated persona (or an individual sampled from one)."""

    name: str
    description: str
    talkativeness: float
    speech: Mapping[str, Any]
    question_rate: float
    emotions: Mapping[str, Any]
    gaze: Mapping[str, Any]
    preferences: Mapping[str, Preference]
    reaction: Mapping[str, float]
    noise: Mapping[str, float]
    individuals: Mapping[str, Any]
    interactions: tuple[Interaction, ...] = ()
    file: str = ""
    individual: str = ""
    deviations: tuple[str, ...] = field(default=())
    #: What the person says: ``{"answers": (...), "questions": (...)}`` (the persona's bank, or
    #: :data:`PHRASES_FILE`'s).
    phrases: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: default_phrases())

    # ------------------------------------------------------------------ preferences
    def robot_value(self, attr: str, robot: ExpressiveState) -> str:
        """The robot's level for a preference attribute (``movements`` -> ``on``/``off``)."""
        if attr == "gesture":
            return robot.gesture_style
        if attr == "movements":
            return "on" if robot.movements else "off"
        if attr == "gaze":
            return "on" if robot.gaze else "off"
        return str(getattr(robot, attr))

    def comfort(self, robot: ExpressiveState) -> float:
        """How comfortable this person is with the robot's expressive state, in [-1, 1].

        Per attribute: +1 at the preferred level, -1 at the farthest level (linear in the ordinal
        distance), or the preference's explicit score of the level (``values``); plus each
        interaction's score where all its conditions hold; weighted by the strengths and
        normalised by their total.
        """
        total = 0.0
        weight = 0.0
        for attr, pref in self.preferences.items():
            total += pref.strength * pref.score(attr, self.robot_value(attr, robot))
            weight += pref.strength
        for inter in self.interactions:
            if all(self.robot_value(a, robot) == lv for a, lv in inter.when.items()):
                total += inter.strength * inter.score
            weight += inter.strength
        return total / weight if weight else 0.0

    @property
    def additive(self) -> bool:
        """Whether comfort is a sum of per-attribute scores, each linear in the distance to a
        preferred level (the shipped personas): then moving towards the preference is always an
        improvement, and a greedy one-step choice is already optimal."""
        return not self.interactions and all(p.values is None for p in self.preferences.values())

    def preferred_state(self, gaze_strategy: str = "human") -> ExpressiveState:
        """The most comfortable robot state (the preferred levels where comfort is additive;
        otherwise the best of all 324 states, ties broken towards the preferred levels)."""
        p = self.preferences
        levels_state = ExpressiveState(
            volume=p["volume"].level,
            speech_rate=p["speech_rate"].level,
            pitch=p["pitch"].level,
            gesture_style=p["gesture"].level,
            movements=p["movements"].level == "on",
            gaze=p["gaze"].level == "on",
            gaze_strategy=gaze_strategy,
        )
        if self.additive:
            return levels_state
        best, best_c = levels_state, self.comfort(levels_state)
        for v, r, pi, g, m, z in itertools.product(
            LEVELS, LEVELS, LEVELS, GESTURE_STYLES, (False, True), (False, True)
        ):
            st = ExpressiveState(
                volume=v,
                speech_rate=r,
                pitch=pi,
                gesture_style=g,
                movements=m,
                gaze=z,
                gaze_strategy=gaze_strategy,
            )
            c = self.comfort(st)
            if c > best_c + 1e-12:
                best, best_c = st, c
        return best

    # ------------------------------------------------------------------ individuals
    def sample_individual(self, seed: int) -> Persona:
        """One person of this persona whose preferences deviate from it (seeded).

        ``individuals.flips`` preferences (at least the minimum) move to another level (the
        opposite end of the scale with probability 0.7; a flipped ``values`` preference becomes
        a linear one at the new level; interactions are kept), every strength is scaled by a
        log-normal factor (``strength_sd``), and talkativeness moves by ``talkativeness_sd``.
        :attr:`deviations` lists what changed, e.g. ``("gesture: vivid -> calm",)``.

        A flipped preference matters to the person: its strength is at least
        ``individuals.flip_strength`` (default :data:`DEFAULT_FLIP_STRENGTH` = 2) times the
        persona's strongest preference, doubled for a shift of half the scale (``normal ->
        low``), so that keeping the persona's level costs the individual the same either way.
        The robot state the persona likes best is then clearly uncomfortable for the person
        (comfort at least 0.4 below their own best state, on the -1..1 scale, for every
        individual of the shipped personas), and the persona-optimal action (e.g. vivid
        gestures) is a bad one for them - what personalisation has to discover.
        """
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(self.name.encode())])
        lo, hi = (int(x) for x in self.individuals["flips"])
        n_flip = int(rng.integers(lo, max(lo, hi) + 1))
        attrs = list(self.preferences)
        flip = set(rng.choice(len(attrs), size=min(n_flip, len(attrs)), replace=False).tolist())
        sd = float(self.individuals["strength_sd"])
        flip_strength = float(self.individuals.get("flip_strength", DEFAULT_FLIP_STRENGTH)) * max(
            (p.strength for p in self.preferences.values()), default=1.0
        )
        prefs: dict[str, Preference] = {}
        devs: list[str] = []
        for i, attr in enumerate(attrs):
            pref = self.preferences[attr]
            strength = float(pref.strength * np.exp(rng.normal(0.0, sd)))
            level = pref.level
            if i in flip:
                others = [lv for lv in PREFERENCE_LEVELS[attr] if lv != pref.level]
                # prefer the opposite end: the most visible deviation
                far = max(
                    others,
                    key=lambda lv: abs(
                        PREFERENCE_LEVELS[attr].index(lv) - PREFERENCE_LEVELS[attr].index(pref.level)
                    ),
                )
                level = far if rng.random() < 0.7 else str(rng.choice(others))
                levels = PREFERENCE_LEVELS[attr]
                shift = abs(levels.index(level) - levels.index(pref.level)) / (len(levels) - 1)
                # half a scale away counts double: the loss at the persona's level is the same
                strength = max(strength, flip_strength / shift)
                devs.append(f"{attr}: {pref.level} -> {level}")
                prefs[attr] = Preference(level, round(strength, 4))  # a flip is linear again
                continue
            prefs[attr] = Preference(level, round(strength, 4), pref.values)
        talk_sd = float(self.individuals["talkativeness_sd"])
        talk = float(np.clip(self.talkativeness + rng.normal(0.0, talk_sd), 0.05, 1.0))
        return dataclasses.replace(
            self,
            preferences=prefs,
            talkativeness=round(talk, 4),
            individual=str(seed),
            deviations=tuple(devs),
        )


def _schema_problems(loaded: Any, schema: dict[str, Any]) -> list[Problem]:
    validator = jsonschema.Draft202012Validator(schema)
    problems = []
    for err in sorted(validator.iter_errors(loaded.data), key=lambda e: list(map(str, e.absolute_path))):
        path = tuple(err.absolute_path)
        msg = err.message
        if err.validator == "additionalProperties":
            extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
            for key in extra:
                problems.append(loaded.problem((*path, key), f"unknown key {key!r}", key=True))
            continue
        where = "/".join(str(p) for p in path) or "persona"
        problems.append(loaded.problem(path, f"{where}: {_concise(err, msg)}"))
    return problems


def _concise(err: Any, msg: str) -> str:
    """A schema message that does not repeat a long value (jsonschema quotes the instance)."""
    limit = err.validator_value
    if err.validator == "maxItems":
        return f"at most {limit} items (got {len(err.instance)})"
    if err.validator == "maxLength":
        return f"at most {limit} characters (got {len(err.instance)})"
    hint = yaml_number_hint(err.instance) if err.validator == "type" else ""
    return (msg if len(msg) <= 200 else msg[:200] + "...") + hint


def _non_finite(loaded: Any, data: Any, path: tuple[Any, ...] = ()) -> list[Problem]:
    """A problem for every .nan / .inf (JSON Schema's minimum and maximum let NaN through)."""
    if isinstance(data, float) and not math.isfinite(data):
        where = "/".join(str(p) for p in path) or "persona"
        return [loaded.problem(path, f"{where}: expected a finite number")]
    if isinstance(data, dict):
        return [p for k, v in data.items() for p in _non_finite(loaded, v, (*path, k))]
    if isinstance(data, list):
        return [p for i, v in enumerate(data) for p in _non_finite(loaded, v, (*path, i))]
    return []


def _check_sums(loaded: Any) -> list[Problem]:
    problems = _non_finite(loaded, loaded.data)
    d = loaded.data
    for path in (("emotions", "base"), ("gaze", "aversion")):
        dist = d.get(path[0], {}).get(path[1], {}) if isinstance(d.get(path[0]), dict) else {}
        if isinstance(dist, dict) and dist and all(isinstance(v, int | float) for v in dist.values()):
            s = sum(dist.values())
            if abs(s - 1.0) > 0.01:
                problems.append(loaded.problem(path, f"{'.'.join(path)} must sum to 1 (sums to {s:.3f})"))
    prefs = d.get("preferences") if isinstance(d.get("preferences"), dict) else {}
    for attr, pref in prefs.items():
        if not isinstance(pref, dict):
            continue
        has_level, values = "level" in pref, pref.get("values")
        if has_level == (values is not None):
            problems.append(
                loaded.problem(
                    ("preferences", attr),
                    f"preferences.{attr}: give either "
                    "'level' (a preferred level) or 'values' (a score per level)",
                )
            )
        elif (
            isinstance(values, dict)
            and attr in PREFERENCE_LEVELS
            and set(values) == set(PREFERENCE_LEVELS[attr])
        ):
            scores = [values[lv] for lv in PREFERENCE_LEVELS[attr]]
            if all(isinstance(x, int | float) for x in scores) and scores.count(max(scores)) > 1:
                problems.append(
                    loaded.problem(
                        ("preferences", attr, "values"),
                        f"preferences.{attr}.values: the best level must be unique",
                    )
                )
    sp = d.get("speech") if isinstance(d.get("speech"), dict) else {}
    for key in ("utterances", "pause_s", "latency_s"):
        v = sp.get(key)
        if isinstance(v, list) and len(v) == 2 and all(isinstance(x, int | float) for x in v) and v[0] > v[1]:
            problems.append(loaded.problem(("speech", key), f"speech.{key}: minimum {v[0]} > maximum {v[1]}"))
    pause = sp.get("pause_s")
    silence = sp.get("silence_s")
    if (
        isinstance(pause, list)
        and len(pause) == 2
        and isinstance(silence, int | float)
        and all(isinstance(x, int | float) for x in pause)
        and pause[1] >= silence
    ):
        problems.append(
            loaded.problem(
                ("speech", "pause_s"),
                "speech.pause_s maximum must be shorter than speech.silence_s "
                "(a pause that long would end the round)",
            )
        )
    return problems


def load_persona_file(path: str | Path) -> Persona:
    """Load and validate one persona file; raises :class:`ValidationError` listing all problems."""
    loaded = load_yaml(path)
    if not isinstance(loaded.data, dict):
        raise ValidationError([Problem(str(path), 1, 1, "a persona file must be a YAML mapping")])
    problems = _schema_problems(loaded, PERSONA_SCHEMA)
    problems += _check_sums(loaded)
    if problems:
        raise ValidationError(problems)
    d = loaded.data
    prefs = {}
    for k, v in d["preferences"].items():
        values = v.get("values")
        if values is not None:
            levels = PREFERENCE_LEVELS[k]
            scores = {lv: float(values[lv]) for lv in levels}
            prefs[k] = Preference(max(levels, key=lambda lv: scores[lv]), float(v["strength"]), scores)
        else:
            prefs[k] = Preference(str(v["level"]), float(v["strength"]))
    interactions = tuple(
        Interaction(
            {a: str(lv) for a, lv in x["when"].items()},
            float(x.get("score", 1.0)),
            float(x["strength"]),
            str(x.get("description", "")),
        )
        for x in d.get("interactions", [])
    )
    return Persona(
        name=d["name"],
        description=str(d.get("description", "")).strip(),
        talkativeness=float(d["talkativeness"]),
        speech=d["speech"],
        question_rate=float(d["question_rate"]),
        emotions=d["emotions"],
        gaze=d["gaze"],
        preferences=prefs,
        reaction={k: float(v) for k, v in d["reaction"].items()},
        noise={k: float(v) for k, v in d["noise"].items()},
        individuals=d["individuals"],
        interactions=interactions,
        file=str(path),
        phrases=_phrases(d["phrases"]) if "phrases" in d else default_phrases(),
    )


def list_personas() -> list[str]:
    """Names of the shipped personas."""
    return sorted(p.stem for p in PERSONA_DIR.glob("*.yaml"))


@lru_cache(maxsize=32)
def _load_cached(path: str, mtime: float) -> Persona:
    return load_persona_file(path)


def persona_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or "/" in name_or_path:
        return p
    path = PERSONA_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        raise ConfigError(
            f"unknown persona {name_or_path!r} (known: {', '.join(list_personas())}; "
            "or give a path to a persona .yaml file)"
        )
    return path


def load_persona(name_or_path: str) -> Persona:
    """A shipped persona by name (``talkative``, ``reserved``, ``anxious``; the look-ahead
    personas ``lively``, ``steady``, ``contrast``) or a persona file path."""
    path = persona_path(name_or_path)
    try:
        mtime = path.stat().st_mtime
    except OSError:
        raise ConfigError(f"persona file {str(path)!r} does not exist") from None
    return _load_cached(str(path), mtime)

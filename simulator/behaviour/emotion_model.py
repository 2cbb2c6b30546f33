"""The emotion model: what the user feels in a round, reported as recognition samples.

The user's latent **mood** (valence, roughly -2..2) comes from the persona and from the quality
of the robot's previous action (see :mod:`simulator.behaviour.generator`). For a round, the probability
of each emotion is the persona's base distribution tilted by the mood: a log-linear shift with
per-emotion valence weights (:data:`VALENCE_WEIGHTS`: happy up, angry / disgust / fear / sad
down, surprise slightly up, neutral unchanged), scaled by ``valence_gain``. Good actions raise
the mood and so shift the user towards positive emotions; bad actions towards negative ones.

Samples are drawn at ``rate_hz`` over the answer; with probability ``emotion_confusion`` a sample
is a random emotion (recognition noise). The robot's features keep only the top 3 emotions of
the round (:func:`framework.interaction.observation.observe_round`), so the top-3 share emerges from the
samples as on a real robot.
"""

from __future__ import annotations

import math
import random
from bisect import bisect_right
from collections.abc import Mapping
from functools import lru_cache
from itertools import accumulate
from typing import Any

from framework.core.events import EMOTIONS

#: How each emotion moves with the user's mood (positive = more likely when pleased).
VALENCE_WEIGHTS: dict[str, float] = {
    "angry": -1.0,
    "disgust": -0.8,
    "fear": -0.9,
    "happy": 1.0,
    "sad": -1.0,
    "surprise": 0.3,
    "neutral": 0.0,
}
POSITIVE: tuple[str, ...] = ("happy", "surprise")
NEGATIVE: tuple[str, ...] = ("angry", "disgust", "fear", "sad")


def emotion_distribution(params: Mapping[str, Any], mood: float) -> tuple[float, ...]:
    """Probabilities of the 7 emotions (in :data:`EMOTIONS` order) for a mood."""
    gain = float(params["valence_gain"])
    base = params["base"]
    logits = [math.log(max(1e-6, float(base[e]))) + gain * mood * VALENCE_WEIGHTS[e] for e in EMOTIONS]
    m = max(logits)
    w = [math.exp(x - m) for x in logits]
    s = sum(w)
    return tuple(x / s for x in w)


@lru_cache(maxsize=256)  # small: a long study must not grow (the sums are cheap anyway)
def _cum(dist: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(accumulate(dist))


def sample_emotions(rng: random.Random, dist: tuple[float, ...], n: int, confusion: float) -> list[int]:
    """``n`` perceived emotion samples (indices into :data:`EMOTIONS`)."""
    cum = _cum(tuple(round(p, 4) for p in dist))
    top = cum[-1]
    bounds = tuple(c / top for c in cum[:-1]) + (2.0,)  # normalised; the last bound catches rounding
    r = rng.random
    k = len(EMOTIONS)
    out: list[int] = []
    for _ in range(n):
        if confusion and r() < confusion:
            out.append(rng.randrange(k))
        else:
            out.append(bisect_right(bounds, r()))
    return out

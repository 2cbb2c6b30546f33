"""Gaze as a discrete-time Markov chain over the six gaze directions (SPEC section 5).

The user's gaze is sampled at a fixed rate over the answer. From eye contact the gaze either
stays or moves to an aversion direction (drawn from the persona's aversion distribution:
interviewees avert mostly sideways); from an averted direction it stays (``persistence``),
returns to contact, or moves to another aversion direction. The chain is built so that its
stationary share of contact equals the *target contact*, which depends on

* the robot's gaze strategy: ``stare`` (constant contact) makes people avert more
  (``stare_penalty``), ``random`` a little (``random_penalty``), ``human`` not at all;
* the robot's gaze behaviour (robot gaze off costs ``gaze_off_penalty``);
* the user's mood (``valence_gain`` per unit of mood: a pleased user looks at the robot more).

Perception noise: with probability ``gaze_confusion`` a sample is reported as a random
direction (the real gaze classifier makes mistakes too).
"""

from __future__ import annotations

import random
from bisect import bisect_right
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from itertools import accumulate
from typing import Any

from framework.core.events import GAZE_DIRECTIONS

CONTACT = 0
N_DIR = len(GAZE_DIRECTIONS)


@dataclass(frozen=True)
class GazeChain:
    """A transition matrix (rows: from, columns: to, in :data:`GAZE_DIRECTIONS` order)."""

    matrix: tuple[tuple[float, ...], ...]

    @property
    def cumulative(self) -> tuple[tuple[float, ...], ...]:
        return _cumulative(self.matrix)

    def stationary(self, iterations: int = 500) -> tuple[float, ...]:
        """Stationary distribution by power iteration (for tests and documentation)."""
        p = [1.0 / N_DIR] * N_DIR
        for _ in range(iterations):
            p = [sum(p[i] * self.matrix[i][j] for i in range(N_DIR)) for j in range(N_DIR)]
        return tuple(p)

    def sample(self, rng: random.Random, start: int, n: int, confusion: float = 0.0) -> tuple[list[int], int]:
        """``n`` perceived directions (indices) starting after state ``start``; returns the
        perceived samples and the true final state (the chain continues into the next round)."""
        cum = self.cumulative
        state = start
        out: list[int] = []
        r = rng.random
        for _ in range(n):
            state = bisect_right(cum[state], r())
            out.append(rng.randrange(N_DIR) if confusion and r() < confusion else state)
        return out, state


@lru_cache(maxsize=4096)
def _cumulative(matrix: tuple[tuple[float, ...], ...]) -> tuple[tuple[float, ...], ...]:
    # the last bound is 2.0 (not ~1.0), so bisect never runs past the last state on rounding
    return tuple(tuple(accumulate(row))[:-1] + (2.0,) for row in matrix)


def target_contact(params: Mapping[str, Any], strategy: str, robot_gaze_on: bool, mood: float) -> float:
    """The stationary share of eye contact for this robot behaviour and mood, in [0.05, 0.95]."""
    c = float(params["contact"])
    if strategy == "stare":
        c -= float(params["stare_penalty"])
    elif strategy == "random":
        c -= float(params["random_penalty"])
    if not robot_gaze_on:
        c -= float(params["gaze_off_penalty"])
    c += float(params["valence_gain"]) * mood
    return min(0.95, max(0.05, c))


@lru_cache(maxsize=4096)
def _build(contact: float, persistence: float, aversion: tuple[float, ...]) -> GazeChain:
    w = aversion
    ret = max(0.02, (1.0 - persistence) * 0.8)  # averted -> contact
    stay_contact = 1.0 - ret * (1.0 - contact) / contact  # solves pi_contact == contact
    stay_contact = min(0.99, max(0.0, stay_contact))
    rows: list[tuple[float, ...]] = []
    rows.append((stay_contact, *((1.0 - stay_contact) * wj for wj in w)))
    for i in range(1, N_DIR):
        move = max(0.0, 1.0 - persistence - ret)
        others = [w[j - 1] if j != i else 0.0 for j in range(1, N_DIR)]
        s = sum(others) or 1.0
        row = [ret] + [move * o / s for o in others]
        row[i] = persistence
        total = sum(row)
        rows.append(tuple(x / total for x in row))
    return GazeChain(tuple(rows))


def gaze_chain(params: Mapping[str, Any], strategy: str, robot_gaze_on: bool, mood: float) -> GazeChain:
    """The transition matrix for a persona's gaze parameters, the robot's behaviour and the mood.

    The target contact is rounded to 0.01 so chains are cached (and identical inputs give
    identical matrices).
    """
    contact = round(target_contact(params, strategy, robot_gaze_on, mood), 2)
    persistence = float(params["persistence"])
    if strategy == "stare":  # under a stare, an averted gaze lingers longer
        persistence = min(0.95, persistence + 0.05)
    aversion = tuple(float(params["aversion"][d]) for d in GAZE_DIRECTIONS[1:])
    return _build(contact, persistence, aversion)

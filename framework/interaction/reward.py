"""The reward of the paper's Eq. 1: R(A) = Q_E(A) + Q_G(A).

Linear in the change of the user's observed behaviour after robot action A:
``Q_E = sum_x alpha_x (e_x_after - e_x_before)`` over the 7 emotions and
``Q_G = sum_y beta_y (g_y_after - g_y_before)`` over the 6 gaze directions. The coefficients are
the paper's by default and configurable per user (the paper's second personalisation lever).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from framework.core.errors import ConfigError
from framework.core.events import EMOTIONS, GAZE_DIRECTIONS
from framework.interaction.observation import RoundObservation

#: The paper's alpha (emotions) and beta (gaze) coefficients.
PAPER_ALPHA: dict[str, float] = dict(zip(EMOTIONS, (-6.75, -5.5, -10.0, 5.5, -2.5, 1.5, 4.0), strict=True))
PAPER_BETA: dict[str, float] = dict(zip(GAZE_DIRECTIONS, (4.0, -1.0, -1.75, 0.5, -3.625, -0.25), strict=True))


@dataclass(frozen=True)
class RewardFunction:
    """Eq. 1 with per-user coefficients."""

    alpha: Mapping[str, float] = field(default_factory=lambda: dict(PAPER_ALPHA))
    beta: Mapping[str, float] = field(default_factory=lambda: dict(PAPER_BETA))

    def __post_init__(self) -> None:
        for name, coeffs, keys in (("alpha", self.alpha, EMOTIONS), ("beta", self.beta, GAZE_DIRECTIONS)):
            unknown = set(coeffs) - set(keys)
            if unknown:
                raise ConfigError(
                    f"reward {name}: unknown keys {sorted(unknown)} (expected {', '.join(keys)})"
                )

    @property
    def alpha_vector(self) -> np.ndarray:
        return np.array([float(self.alpha.get(e, 0.0)) for e in EMOTIONS])

    @property
    def beta_vector(self) -> np.ndarray:
        return np.array([float(self.beta.get(g, 0.0)) for g in GAZE_DIRECTIONS])

    @property
    def weights(self) -> np.ndarray:
        """The 13 weights over the (emotion, gaze) 'after' columns, in feature order."""
        return np.concatenate([self.alpha_vector, self.beta_vector])

    def emotion_quality(self, before: RoundObservation, after: RoundObservation) -> float:
        return float(self.alpha_vector @ (after.emotion_vector() - before.emotion_vector()))

    def gaze_quality(self, before: RoundObservation, after: RoundObservation) -> float:
        return float(self.beta_vector @ (after.gaze_vector() - before.gaze_vector()))

    def __call__(self, before: RoundObservation, after: RoundObservation) -> float:
        """R(A) for the change from ``before`` to ``after`` the action."""
        return self.emotion_quality(before, after) + self.gaze_quality(before, after)

    def from_vectors(self, before13: np.ndarray, after13: np.ndarray) -> np.ndarray:
        """Vectorised R over rows of 13 columns (7 emotion + 6 gaze shares)."""
        out: np.ndarray = (np.asarray(after13) - np.asarray(before13)) @ self.weights
        return out


PAPER_REWARD = RewardFunction()


def reward_function(spec: RewardFunction | Mapping[str, Any] | None) -> RewardFunction:
    """The reward ``spec`` describes: a :class:`RewardFunction` as it is, None for the paper's, or
    a mapping ``{"alpha": {...}, "beta": {...}}`` of coefficients that replace some of the
    paper's (an unknown key, emotion or gaze direction is a :class:`ConfigError`)."""
    if spec is None:
        return PAPER_REWARD
    if isinstance(spec, RewardFunction):
        return spec
    if not isinstance(spec, Mapping):
        raise ConfigError(f"expected a mapping with 'alpha' and/or 'beta', not {type(spec).__name__}")
    unknown = sorted(set(spec) - {"alpha", "beta"})
    if unknown:
        raise ConfigError(f"unknown keys {unknown} (expected alpha, beta)")
    parts: dict[str, dict[str, float]] = {}
    for key, paper in (("alpha", PAPER_ALPHA), ("beta", PAPER_BETA)):
        given = spec.get(key, {})
        if not isinstance(given, Mapping):
            raise ConfigError(f"{key} must be a mapping of coefficients (got {given!r})")
        for name, value in given.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{key} {name!r} must be a number (got {value!r})")
        parts[key] = {**paper, **given}
    return RewardFunction(alpha=parts["alpha"], beta=parts["beta"])

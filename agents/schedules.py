"""Exploration schedules.

``exponential`` follows Gülsøy and Kancharla: epsilon starts at ``start`` and is
multiplied by ``decay`` after every finished episode, never going below
``minimum`` (Kancharla: "if the minimum of 0.01 is reached, the decay ceases").
``linear`` goes from ``start`` to ``minimum`` over ``decay_steps`` env steps, as
Stable-Baselines3 and CleanRL do. ``constant`` stays at ``start``.
``piecewise`` interpolates linearly between (episode, epsilon) knots and holds
the last value (Slides 2019's discretised SARSA).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np

ScheduleKind = Literal["exponential", "linear", "constant", "piecewise"]


@dataclass(frozen=True)
class EpsilonSchedule:
    kind: ScheduleKind
    start: float
    minimum: float
    decay: float = 1.0  # per-episode factor (exponential)
    decay_steps: int = 1  # env steps to reach the minimum (linear)
    knot_episodes: tuple[float, ...] = ()  # piecewise
    knot_values: tuple[float, ...] = ()

    def value(self, episode: int, step: int) -> float:
        """Epsilon after ``episode`` finished episodes and ``step`` env steps.

        >>> EpsilonSchedule("exponential", 1.0, 0.01, 0.5, 0).value(episode=2, step=0)
        0.25
        >>> EpsilonSchedule("linear", 1.0, 0.0, 0.0, 100).value(episode=0, step=25)
        0.75
        >>> EpsilonSchedule("piecewise", 0, 0, knot_episodes=(0, 10), knot_values=(1, 0.5)
        ...                 ).value(episode=5, step=0)
        0.75
        """
        if self.kind == "exponential":
            return max(self.minimum, self.start * self.decay**episode)
        if self.kind == "linear":
            fraction = min(1.0, step / self.decay_steps)
            return self.start + fraction * (self.minimum - self.start)
        if self.kind == "constant":
            return self.start
        return float(np.interp(episode, self.knot_episodes, self.knot_values))


def check_knots(episodes: tuple[float, ...], values: tuple[float, ...]) -> str | None:
    """What is wrong with piecewise knots, or None."""
    if len(episodes) != len(values) or not episodes:
        return "needs as many knot episodes as knot values, at least one"
    if any(b <= a for a, b in itertools.pairwise(episodes)):
        return "knot episodes must increase"
    if any(not 0.0 <= v <= 1.0 for v in values):
        return "knot values must lie in [0, 1]"
    return None

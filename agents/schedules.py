"""Exploration schedules.

``exponential`` follows seeds 001 and 002: epsilon starts at ``start`` and is
multiplied by ``decay`` after every finished episode, never going below
``minimum`` (seed 002: "if the minimum of 0.01 is reached, the decay ceases").
``linear`` goes from ``start`` to ``minimum`` over ``decay_steps`` env steps, as
Stable-Baselines3 and CleanRL do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

ScheduleKind = Literal["exponential", "linear"]


@dataclass(frozen=True)
class EpsilonSchedule:
    kind: ScheduleKind
    start: float
    minimum: float
    decay: float  # per-episode factor (exponential)
    decay_steps: int  # env steps to reach the minimum (linear)

    def value(self, episode: int, step: int) -> float:
        """Epsilon after ``episode`` finished episodes and ``step`` env steps.

        >>> EpsilonSchedule("exponential", 1.0, 0.01, 0.5, 0).value(episode=2, step=0)
        0.25
        >>> EpsilonSchedule("linear", 1.0, 0.0, 0.0, 100).value(episode=0, step=25)
        0.75
        """
        if self.kind == "exponential":
            return max(self.minimum, self.start * self.decay**episode)
        fraction = min(1.0, step / self.decay_steps)
        return self.start + fraction * (self.minimum - self.start)

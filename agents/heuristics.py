"""Hand-written LunarLander controllers, run through the same trial path as learners.

``heuristic_gym`` is Gymnasium's own ``lunar_lander.heuristic`` (Powered Landing's
heuristic). ``heuristic_value`` is Diallo & Chupik's value-function heuristic: a
target angle

    theta_t = clamp(angle_from_x * x + vx, -angle_limit, angle_limit)

and one value per action,

    V0 = noop_value
    V1 = angle_gain * (theta_t - theta) - spin_gain * omega      (left engine)
    V2 = -vy * (1 / (descent_scale * y) + descent_offset)         (main engine)
    V3 = -angle_gain * (theta_t - theta) + spin_gain * omega     (right engine)

taking the largest, and doing nothing once either leg touches the ground.
Diallo & Chupik's constants are the defaults; ``grid_heuristic`` searches around them.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic as gym_heuristic

from agents.base import Budget, EnvSpec, Reporter, RunResult
from agents.config import check_range
from agents.rollout import play

# 1 / (descent_scale * y) is undefined on the pad's level; y is clamped here.
MIN_HEIGHT = 1e-3


@dataclass(frozen=True)
class GymHeuristicConfig:
    """Gymnasium's hand-written controller has no hyperparameters."""


@dataclass(frozen=True)
class ValueHeuristicConfig:
    """Diallo & Chupik's value-function heuristic; defaults are the paper's constants."""

    angle_from_x: float = 0.15
    """Target angle per unit of horizontal offset."""
    angle_limit: float = 0.4
    """Clamp of the target angle (radians), so the lander never tips over."""
    angle_gain: float = 4.0
    """Weight of the angle error in the side-engine values."""
    spin_gain: float = 3.0
    """Weight of the angular velocity in the side-engine values."""
    descent_scale: float = 12.0
    """The 12 of V2 = -vy (1/(12 y) + 0.5): slow down harder near the ground."""
    descent_offset: float = 0.5
    """The 0.5 of V2: how much falling speed alone is worth the main engine."""
    noop_value: float = 0.15
    """Value of doing nothing, against which the engines compete."""

    def __post_init__(self) -> None:
        check_range("angle_limit", self.angle_limit, 0.0, low_open=True)
        check_range("descent_scale", self.descent_scale, 0.0, low_open=True)


class ValueHeuristicPolicy:
    def __init__(self, config: ValueHeuristicConfig) -> None:
        self.c = config

    def values(self, observations: np.ndarray) -> np.ndarray:
        """The four action values ``[N, 4]`` of each observation (legs ignored)."""
        c = self.c
        x, y, vx, vy, angle, omega, _, _ = np.asarray(observations, dtype=np.float64).T
        target = np.clip(c.angle_from_x * x + vx, -c.angle_limit, c.angle_limit)
        turn = c.angle_gain * (target - angle)
        spin = c.spin_gain * omega
        return np.stack(
            [
                np.full_like(x, c.noop_value),
                turn - spin,
                -vy * (1.0 / (c.descent_scale * np.maximum(y, MIN_HEIGHT)) + c.descent_offset),
                -turn + spin,
            ],
            axis=1,
        )

    def act(self, observations: np.ndarray) -> np.ndarray:
        observations = np.asarray(observations)
        actions = self.values(observations).argmax(axis=1)
        actions[(observations[:, 6] > 0.5) | (observations[:, 7] > 0.5)] = 0
        return actions


class GymHeuristicPolicy:
    # The controller only looks at env.unwrapped.continuous; this is the discrete env.
    _ENV = SimpleNamespace(unwrapped=SimpleNamespace(continuous=False))

    def act(self, observations: np.ndarray) -> np.ndarray:
        return np.array([gym_heuristic(self._ENV, obs) for obs in observations], dtype=np.int64)


def load_gym(config: GymHeuristicConfig, weights: None, env: EnvSpec,
             seed: int) -> GymHeuristicPolicy:  # fmt: skip
    return GymHeuristicPolicy()


def load_value(config: ValueHeuristicConfig, weights: None, env: EnvSpec,
               seed: int) -> ValueHeuristicPolicy:  # fmt: skip
    return ValueHeuristicPolicy(config)


def train_gym(config: GymHeuristicConfig, env: EnvSpec, seed: int, budget: Budget,
              reporter: Reporter | None = None) -> RunResult:  # fmt: skip
    """Play Gymnasium's heuristic for the budget (nothing to learn)."""
    return play(GymHeuristicPolicy(), env, seed, budget, reporter)


def train_value(config: ValueHeuristicConfig, env: EnvSpec, seed: int, budget: Budget,
                reporter: Reporter | None = None) -> RunResult:  # fmt: skip
    """Play Diallo & Chupik's value heuristic for the budget (nothing to learn)."""
    return play(ValueHeuristicPolicy(config), env, seed, budget, reporter)

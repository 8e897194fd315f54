"""Uniform random actions: the baseline every method must beat (Slides 2019: about -175)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.base import Budget, EnvSpec, Reporter, RunResult
from agents.rollout import play


@dataclass(frozen=True)
class RandomConfig:
    """The random agent has no hyperparameters."""


class RandomPolicy:
    """Uniform random actions from its own seeded generator."""

    def __init__(self, n_actions: int, seed: int) -> None:
        self.n_actions = n_actions
        self.rng = np.random.default_rng(seed)

    def act(self, observations: np.ndarray) -> np.ndarray:
        return self.rng.integers(0, self.n_actions, size=len(observations))


def train(config: RandomConfig, env: EnvSpec, seed: int, budget: Budget,
          reporter: Reporter | None = None) -> RunResult:  # fmt: skip
    """Play random actions for the budget."""
    return play(load_policy(config, None, env, seed), env, seed, budget, reporter)


def load_policy(config: RandomConfig, weights: None, env: EnvSpec, seed: int) -> RandomPolicy:
    return RandomPolicy(env.dims()[1], seed)

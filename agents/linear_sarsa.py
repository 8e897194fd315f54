"""Episodic semi-gradient SARSA with linear function approximation (Slides 2019).

    q(s, a, w) = w_a . x(s)                                   (Slides 2019, eq. 1)
    grad_w q(s, a, w) = x(s)                                   (eq. 2)
    w_a <- w_a + alpha [R + gamma q(S', A', w) - q(S, A, w)] x(S)   (eq. 3)

with no bootstrap from a true terminal state. The features x(s) are built
from the state scaled to [0, 1] per dimension (clipped to fixed ranges), the
two leg flags and a bias:

- ``raw``: the scaled state itself (Slides 2019's choice; 9 features);
- ``polynomial``: every monomial of the scaled state up to ``degree``;
- ``rbf``: ``rbf_count`` Gaussian bumps of width ``rbf_width`` at centres
  drawn once from the run's seed, over the six continuous dimensions;
- ``tile``: ``tilings`` offset grids of ``tiles`` per dimension over the six
  continuous dimensions (one active tile per tiling), with the step size
  divided by the number of tilings as Sutton and Barto (9.5.4) advise.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from agents.base import Budget, EnvSpec, EpisodeLog, Reporter, RunResult, format_bytes
from agents.config import check_range
from agents.schedules import EpsilonSchedule
from agents.td import run_td
from agents.validation import ConfigError

# Ranges each continuous dimension is scaled from (and clipped to).
LOW = np.array([-1.0, -0.1, -1.5, -1.5, -0.8, -1.5])
HIGH = np.array([1.0, 1.5, 1.5, 0.5, 0.8, 1.5])


@dataclass(frozen=True)
class LinearSarsaConfig:
    """Hyperparameters of linear SARSA. Defaults follow Slides 2019's best run."""

    alpha: float = 0.1
    """Step size (Slides 2019's best: 0.1)."""
    gamma: float = 0.9
    """Discount factor (Slides 2019's best: 0.9)."""
    features: Literal["raw", "polynomial", "rbf", "tile"] = "raw"
    """Feature construction (see the module docstring)."""
    degree: int = 2
    """Polynomial features: highest total degree."""
    rbf_count: int = 64
    """RBF features: number of centres."""
    rbf_width: float = 0.2
    """RBF features: width in scaled units."""
    tilings: int = 8
    """Tile coding: number of offset tilings."""
    tiles: int = 6
    """Tile coding: tiles per dimension in each tiling."""
    epsilon_schedule: Literal["constant", "exponential"] = "exponential"
    """Exploration: constant epsilon_start, or x epsilon_decay per episode."""
    epsilon_start: float = 1.0
    epsilon_min: float = 0.01
    epsilon_decay: float = 0.995
    memory_limit_gib: float = 2.0
    """Largest weight matrix allowed; refused before allocation."""

    def __post_init__(self) -> None:
        check_range("alpha", self.alpha, 0.0, low_open=True)
        check_range("gamma", self.gamma, 0.0, 1.0)
        for key in ("degree", "rbf_count", "tilings", "tiles"):
            check_range(key, getattr(self, key), 1)
        check_range("rbf_width", self.rbf_width, 0.0, low_open=True)
        for key in ("epsilon_start", "epsilon_min"):
            check_range(key, getattr(self, key), 0.0, 1.0)
        check_range("epsilon_decay", self.epsilon_decay, 0.0, 1.0, low_open=True)
        size = self.weights_bytes(4)
        if size > self.memory_limit_gib * 2**30:
            raise ConfigError("features", f"{self.feature_count()} features take "
                              f"{format_bytes(size)}, over memory_limit_gib")  # fmt: skip

    def weights_bytes(self, n_actions: int) -> int:
        return self.feature_count() * n_actions * 8  # float64

    def memory_parts(self, obs_dim: int, n_actions: int) -> dict[str, int]:
        """Bytes a run allocates (see ``agents.base.trial_memory``): its weights."""
        return {"weights": self.weights_bytes(n_actions)}

    def feature_count(self) -> int:
        if self.features == "raw":
            return 9
        if self.features == "polynomial":
            return math.comb(8 + self.degree, self.degree)  # monomials of 8 variables
        if self.features == "rbf":
            return self.rbf_count + 3
        return self.tilings * self.tiles**6 + 3

    def step_size(self) -> float:
        return self.alpha / self.tilings if self.features == "tile" else self.alpha


def scaled(obs: np.ndarray) -> np.ndarray:
    """The six continuous dimensions scaled to [0, 1] (clipped), then the leg flags."""
    unit = np.clip((obs[..., :6] - LOW) / (HIGH - LOW), 0.0, 1.0)
    return np.concatenate([unit, obs[..., 6:8]], axis=-1)


class Features:
    """x(s) as (indices, values): the nonzero entries of the feature vector."""

    def __init__(self, config: LinearSarsaConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.count = config.feature_count()
        if config.features == "polynomial":
            self.monomials = [
                combo for d in range(config.degree + 1)
                for combo in itertools.combinations_with_replacement(range(8), d)
            ]  # fmt: skip
        if config.features == "rbf":
            self.centers = rng.random((config.rbf_count, 6))
        if config.features == "tile":
            self.offsets = np.arange(config.tilings)[:, None] / config.tilings  # in tile units
            self.strides = config.tiles ** np.arange(6)

    def __call__(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = scaled(np.asarray(obs, dtype=np.float64))
        kind = self.config.features
        if kind == "raw":
            return np.arange(9), np.append(s, 1.0)
        if kind == "polynomial":
            values = np.array([np.prod(s[list(m)]) if m else 1.0 for m in self.monomials])
            return np.arange(self.count), values
        legs_and_bias = np.append(s[6:8], 1.0)
        if kind == "rbf":
            bumps = np.exp(-((s[:6] - self.centers) ** 2).sum(1) / (2 * self.config.rbf_width**2))
            return np.arange(self.count), np.concatenate([bumps, legs_and_bias])
        tiles = self.config.tiles
        # Each tiling shifts the grid by a fraction of a tile; the top edge stays in the last tile.
        cells = np.minimum(np.floor(s[:6] * tiles + self.offsets), tiles - 1).astype(np.int64)
        active = np.arange(self.config.tilings) * tiles**6 + cells @ self.strides
        extra = self.count - 3 + np.arange(3)
        return np.concatenate([active, extra]), np.concatenate(
            [np.ones(self.config.tilings), legs_and_bias]
        )


class GreedyLinearPolicy:
    def __init__(self, weights: np.ndarray, features: Features) -> None:
        self.weights, self.features = weights, features

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        index, values = self.features(obs)
        return values @ self.weights[index]

    def act(self, observations: np.ndarray) -> np.ndarray:
        return np.array([self.q_values(o).argmax() for o in observations], dtype=np.int64)


def load_policy(config: LinearSarsaConfig, weights: dict[str, torch.Tensor], env: EnvSpec,
                seed: int) -> GreedyLinearPolicy:  # fmt: skip
    features = Features(config, np.random.default_rng(seed))
    if "centers" in weights:
        features.centers = weights["centers"].numpy()
    return GreedyLinearPolicy(weights["weights"].numpy(), features)


def sarsa_update(weights: np.ndarray, x: tuple[np.ndarray, np.ndarray], action: int,
                 reward: float, next_q: float, terminated: bool, alpha: float,
                 gamma: float) -> float:  # fmt: skip
    """Slides 2019's eq. 3 in place: w_a += alpha * delta * x(s). Returns delta."""
    index, values = x
    q = float(values @ weights[index, action])
    delta = reward + (0.0 if terminated else gamma * next_q) - q
    weights[index, action] += alpha * delta * values
    return delta


def train(config: LinearSarsaConfig, env: EnvSpec, seed: int, budget: Budget,
          reporter: Reporter | None = None) -> RunResult:  # fmt: skip
    """Linear semi-gradient SARSA for the budget."""
    start = time.perf_counter()
    instance = env.make()
    n_actions = int(instance.action_space.n)
    rng = np.random.default_rng(seed)
    features = Features(config, rng)
    weights = np.zeros((features.count, n_actions))
    policy = GreedyLinearPolicy(weights, features)
    schedule = EpsilonSchedule(config.epsilon_schedule, config.epsilon_start,
                               config.epsilon_min, config.epsilon_decay)  # fmt: skip
    alpha = config.step_size()

    def choose(x: tuple[np.ndarray, np.ndarray], epsilon: float) -> tuple[int, float]:
        q = x[1] @ weights[x[0]]
        action = int(rng.integers(n_actions)) if rng.random() < epsilon else int(q.argmax())
        return action, float(q[action])

    def learn(x: tuple[np.ndarray, np.ndarray], action: int, reward: float, _: Any,
              next_action: int, next_q: float, terminated: bool) -> float:  # fmt: skip
        return sarsa_update(weights, x, action, reward, next_q, terminated, alpha, config.gamma)

    log = EpisodeLog(reporter)
    steps, reason = run_td(instance, seed, budget, log, schedule.value, features, choose, learn)
    instance.close()
    saved = {"weights": torch.from_numpy(weights)}
    if config.features == "rbf":
        saved["centers"] = torch.from_numpy(features.centers)
    return log.result(steps, reason, start, policy, weights=saved)

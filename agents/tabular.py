"""Tabular Q-learning and SARSA on a binned LunarLander state.

Slides 2019 trained SARSA on a discretised state (gamma 0.95, alpha 0.2, a
piecewise-linear epsilon, 20k episodes); Powered Landing and Diallo & Chupik tried tabular
Q-learning, and Diallo & Chupik's ran out of memory at 40 GB because its table was
a dictionary that grew with every new state. Here the table is one dense,
preallocated array sized from the bins: the six continuous dimensions
(x, y, vx, vy, angle, angular velocity) are each clipped to a range and cut
into equal bins, the two leg flags are two bins each. A configuration whose
table would exceed ``memory_limit_gib`` is refused before anything is
allocated.

Updates (Sutton and Barto 6.4, 6.5), with no bootstrapping from a true
terminal state and bootstrapping through a time-limit truncation:

    SARSA:       Q(s,a) += alpha * (r + gamma * Q(s', a')       - Q(s,a))
    Q-learning:  Q(s,a) += alpha * (r + gamma * max_b Q(s', b)  - Q(s,a))
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

from agents.base import Budget, EnvSpec, EpisodeLog, Reporter, RunResult, format_bytes
from agents.config import check_range
from agents.schedules import EpsilonSchedule, check_knots
from agents.td import run_td
from agents.validation import ConfigError

DIMENSIONS = ("x", "y", "vx", "vy", "angle", "omega")
BYTES_PER_VALUE = 8  # float64 table


@dataclass(frozen=True)
class TabularConfig:
    """Hyperparameters of tabular SARSA / Q-learning. Defaults follow Slides 2019."""

    alpha: float = 0.2
    """Step size."""
    gamma: float = 0.95
    """Discount factor."""
    bins_x: int = 8
    bins_y: int = 8
    bins_vx: int = 8
    bins_vy: int = 8
    bins_angle: int = 8
    bins_omega: int = 8
    low_x: float = -1.0
    high_x: float = 1.0
    low_y: float = -0.1
    high_y: float = 1.5
    low_vx: float = -1.5
    high_vx: float = 1.5
    low_vy: float = -1.5
    high_vy: float = 0.5
    low_angle: float = -0.8
    high_angle: float = 0.8
    low_omega: float = -1.5
    high_omega: float = 1.5
    epsilon_schedule: Literal["constant", "exponential", "piecewise"] = "piecewise"
    """constant: epsilon_start; exponential: x epsilon_decay per episode; piecewise: knots."""
    epsilon_start: float = 1.0
    epsilon_min: float = 0.01
    epsilon_decay: float = 0.999
    epsilon_episodes: tuple[float, ...] = (0.0, 5000.0, 15000.0)
    """Piecewise knots: episodes (Slides 2019 used a piecewise-linear schedule)."""
    epsilon_values: tuple[float, ...] = (1.0, 0.1, 0.01)
    """Piecewise knots: epsilon at those episodes (held after the last)."""
    memory_limit_gib: float = 2.0
    """Largest Q-table allowed; a bigger bin grid is refused before allocation."""

    def __post_init__(self) -> None:
        check_range("alpha", self.alpha, 0.0, 1.0, low_open=True)
        check_range("gamma", self.gamma, 0.0, 1.0)
        for name in DIMENSIONS:
            check_range(f"bins_{name}", getattr(self, f"bins_{name}"), 1)
            if getattr(self, f"low_{name}") >= getattr(self, f"high_{name}"):
                raise ConfigError(f"low_{name}", f"must be below high_{name}")
        for key in ("epsilon_start", "epsilon_min"):
            check_range(key, getattr(self, key), 0.0, 1.0)
        check_range("epsilon_decay", self.epsilon_decay, 0.0, 1.0, low_open=True)
        problem = check_knots(self.epsilon_episodes, self.epsilon_values)
        if problem:
            raise ConfigError("epsilon_episodes", problem)
        if self.table_bytes(4) > self.memory_limit_gib * 2**30:
            raise ConfigError(
                "bins",
                f"a {' x '.join(map(str, self.shape(4)))} Q-table takes "
                f"{format_bytes(self.table_bytes(4))}, over memory_limit_gib "
                f"({self.memory_limit_gib}); use fewer bins",
            )

    def shape(self, n_actions: int) -> tuple[int, ...]:
        return (*(getattr(self, f"bins_{d}") for d in DIMENSIONS), 2, 2, n_actions)

    def table_bytes(self, n_actions: int) -> int:
        return math.prod(self.shape(n_actions)) * BYTES_PER_VALUE

    def memory_parts(self, obs_dim: int, n_actions: int) -> dict[str, int]:
        """Bytes a run allocates (see ``agents.base.trial_memory``): its Q-table.
        ``memory_limit_gib`` caps it above; the machine's memory caps it too, at plan
        time, when the limit is raised past what the machine has."""
        return {"Q-table": self.table_bytes(n_actions)}

    def epsilon(self) -> EpsilonSchedule:
        return EpsilonSchedule(
            self.epsilon_schedule, self.epsilon_start, self.epsilon_min, self.epsilon_decay,
            knot_episodes=self.epsilon_episodes, knot_values=self.epsilon_values,
        )  # fmt: skip


class Discretizer:
    """Maps observations to table cells: per-dimension bins, leg flags as 0/1."""

    def __init__(self, config: TabularConfig) -> None:
        self.low = np.array([getattr(config, f"low_{d}") for d in DIMENSIONS])
        high = np.array([getattr(config, f"high_{d}") for d in DIMENSIONS])
        self.bins = np.array([getattr(config, f"bins_{d}") for d in DIMENSIONS])
        self.scale = self.bins / (high - self.low)

    def cells(self, observations: np.ndarray) -> tuple[np.ndarray, ...]:
        """Index arrays, one per table axis but the last, for a batch of observations."""
        obs = np.asarray(observations, dtype=np.float64)
        index = np.floor((obs[:, :6] - self.low) * self.scale).astype(np.int64)
        index = np.clip(index, 0, self.bins - 1)
        legs = (obs[:, 6:8] > 0.5).astype(np.int64)
        return (*index.T, *legs.T)

    def cell(self, observation: np.ndarray) -> tuple[int, ...]:
        return tuple(int(i[0]) for i in self.cells(observation[None]))


class GreedyTablePolicy:
    def __init__(self, table: np.ndarray, discretizer: Discretizer) -> None:
        self.table, self.discretizer = table, discretizer

    def act(self, observations: np.ndarray) -> np.ndarray:
        return self.table[self.discretizer.cells(observations)].argmax(axis=1)


def load_policy(config: TabularConfig, weights: dict[str, torch.Tensor], env: EnvSpec,
                seed: int) -> GreedyTablePolicy:  # fmt: skip
    return GreedyTablePolicy(weights["q_table"].numpy(), Discretizer(config))


def td_update(table: np.ndarray, cell: tuple, action: int, reward: float, target_value: float,
              terminated: bool, alpha: float, gamma: float) -> float:  # fmt: skip
    """One tabular TD update in place; returns the TD error.

    ``target_value`` is Q(s', a') for SARSA or max_b Q(s', b) for Q-learning.
    """
    bootstrap = 0.0 if terminated else gamma * target_value
    error = reward + bootstrap - table[cell][action]
    table[cell][action] += alpha * error
    return error


def train_sarsa(config: TabularConfig, env: EnvSpec, seed: int, budget: Budget,
                reporter: Reporter | None = None) -> RunResult:  # fmt: skip
    """Tabular SARSA (on-policy) for the budget."""
    return _train(config, env, seed, budget, reporter, sarsa=True)


def train_qlearning(
    config: TabularConfig, env: EnvSpec, seed: int, budget: Budget,
    reporter: Reporter | None = None,
) -> RunResult:  # fmt: skip
    """Tabular Q-learning (off-policy) for the budget."""
    return _train(config, env, seed, budget, reporter, sarsa=False)


def _train(config: TabularConfig, env: EnvSpec, seed: int, budget: Budget,
           reporter: Reporter | None, sarsa: bool) -> RunResult:  # fmt: skip
    start = time.perf_counter()
    instance = env.make()
    n_actions = int(instance.action_space.n)
    table = np.zeros(config.shape(n_actions), dtype=np.float64)
    discretizer = Discretizer(config)
    rng = np.random.default_rng(seed)
    schedule = config.epsilon()

    def choose(cell: tuple, epsilon: float) -> tuple[int, None]:
        if rng.random() < epsilon:
            return int(rng.integers(n_actions)), None
        return int(table[cell].argmax()), None

    def learn(cell: tuple, action: int, reward: float, next_cell: tuple, next_action: int,
              _: None, terminated: bool) -> float:  # fmt: skip
        value = table[next_cell][next_action] if sarsa else table[next_cell].max()
        return td_update(table, cell, action, reward, float(value), terminated, config.alpha,
                         config.gamma)  # fmt: skip

    log = EpisodeLog(reporter)
    steps, reason = run_td(instance, seed, budget, log, schedule.value, discretizer.cell,
                           choose, learn)  # fmt: skip
    instance.close()
    return log.result(steps, reason, start, GreedyTablePolicy(table, discretizer),
                      weights={"q_table": torch.from_numpy(table)})  # fmt: skip

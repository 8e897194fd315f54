"""Experience replay for a population of agents: preallocated numpy rings.

Agent ``k`` owns row ``k`` of every array and its own capacity (at most the
array width), so agents with different buffer sizes share one allocation.
Each agent samples with its own generator: what one agent draws never depends
on its neighbours.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np


class Batch(NamedTuple):
    """A sampled minibatch, shaped ``[agents, batch, ...]``."""

    obs: np.ndarray  # float32 [K, B, obs_dim]
    actions: np.ndarray  # int64 [K, B]
    rewards: np.ndarray  # float32 [K, B]
    next_obs: np.ndarray  # float32 [K, B, obs_dim]
    terminated: np.ndarray  # float32 [K, B]: 1.0 where the episode truly ended


class ReplayRing:
    """K ring buffers of transitions ``(s, a, r, s', terminated)``.

    ``terminated`` is stored, not ``done``: a time-limit truncation is not a
    terminal state, so the TD target still bootstraps from ``s'`` there.
    """

    def __init__(self, capacities: Sequence[int], obs_dim: int) -> None:
        self.capacity = np.asarray(capacities, dtype=np.int64)
        if (self.capacity <= 0).any():
            raise ValueError(f"buffer capacities must be positive, got {list(capacities)}")
        agents, width = len(self.capacity), int(self.capacity.max())
        self.obs = np.zeros((agents, width, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((agents, width, obs_dim), dtype=np.float32)
        self.actions = np.zeros((agents, width), dtype=np.int64)
        self.rewards = np.zeros((agents, width), dtype=np.float32)
        self.terminated = np.zeros((agents, width), dtype=np.float32)
        self.position = np.zeros(agents, dtype=np.int64)  # next slot to write
        self.size = np.zeros(agents, dtype=np.int64)

    def add(
        self,
        agents: np.ndarray,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> None:
        """Store one transition for each agent index in ``agents`` (rows aligned)."""
        slots = self.position[agents]
        self.obs[agents, slots] = obs
        self.next_obs[agents, slots] = next_obs
        self.actions[agents, slots] = actions
        self.rewards[agents, slots] = rewards
        self.terminated[agents, slots] = terminated
        self.position[agents] = (slots + 1) % self.capacity[agents]
        self.size[agents] = np.minimum(self.size[agents] + 1, self.capacity[agents])

    def sample(
        self, agents: np.ndarray, batch_size: int, rngs: Sequence[np.random.Generator]
    ) -> Batch:
        """``batch_size`` uniform draws (with replacement) from each listed agent's ring.

        ``rngs`` is indexed by agent, so only the listed agents' generators advance.
        """
        index = np.empty((len(agents), batch_size), dtype=np.int64)
        for row, agent in enumerate(agents):
            if self.size[agent] == 0:
                raise ValueError(f"agent {agent} has an empty replay buffer")
            index[row] = rngs[agent].integers(0, self.size[agent], size=batch_size)
        rows = np.asarray(agents)[:, None]
        return Batch(
            obs=self.obs[rows, index],
            actions=self.actions[rows, index],
            rewards=self.rewards[rows, index],
            next_obs=self.next_obs[rows, index],
            terminated=self.terminated[rows, index],
        )

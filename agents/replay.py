"""Experience replay for a population of agents: preallocated numpy rings.

All agents' rings live in one set of flat arrays; agent ``k`` owns the
segment ``[offset[k], offset[k] + capacity[k])``, so agents with different
buffer sizes share one allocation without padding, and adding or sampling
for many agents is one vectorised index operation. Each agent samples with
its own generator: what one agent draws never depends on its neighbours.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

BYTES_PER_TRANSITION_AND_DIM = 8  # obs and next_obs, float32 each
BYTES_PER_TRANSITION = 16  # action (int64), reward and terminated (float32)


class Batch(NamedTuple):
    """A sampled minibatch, shaped ``[agents, batch, ...]``."""

    obs: np.ndarray  # float32 [K, B, obs_dim]
    actions: np.ndarray  # int64 [K, B]
    rewards: np.ndarray  # float32 [K, B]
    next_obs: np.ndarray  # float32 [K, B, obs_dim]
    terminated: np.ndarray  # float32 [K, B]: 1.0 where the episode truly ended


def replay_bytes(capacities: Sequence[int], obs_dim: int) -> int:
    """Memory the rings of these capacities take."""
    per = obs_dim * BYTES_PER_TRANSITION_AND_DIM + BYTES_PER_TRANSITION
    return int(sum(capacities)) * per


class ReplayRing:
    """K ring buffers of transitions ``(s, a, r, s', terminated)``.

    ``terminated`` is stored, not ``done``: a time-limit truncation is not a
    terminal state, so the TD target still bootstraps from ``s'`` there.
    """

    def __init__(self, capacities: Sequence[int], obs_dim: int) -> None:
        self.capacity = np.asarray(capacities, dtype=np.int64)
        if self.capacity.ndim != 1 or (self.capacity <= 0).any():
            raise ValueError(f"buffer capacities must be positive, got {list(capacities)}")
        self.offset = np.concatenate([[0], np.cumsum(self.capacity)[:-1]])
        total = int(self.capacity.sum())
        self.obs = np.zeros((total, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((total, obs_dim), dtype=np.float32)
        self.actions = np.zeros(total, dtype=np.int64)
        self.rewards = np.zeros(total, dtype=np.float32)
        self.terminated = np.zeros(total, dtype=np.float32)
        self.position = np.zeros(len(self.capacity), dtype=np.int64)  # next slot to write
        self.size = np.zeros(len(self.capacity), dtype=np.int64)

    def segment(self, agent: int) -> slice:
        """Where agent ``agent``'s ring lives in the flat arrays (in slot order)."""
        start = int(self.offset[agent])
        return slice(start, start + int(self.capacity[agent]))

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
        position = self.position[agents]
        slots = self.offset[agents] + position
        self.obs[slots] = obs
        self.next_obs[slots] = next_obs
        self.actions[slots] = actions
        self.rewards[slots] = rewards
        self.terminated[slots] = terminated
        capacity = self.capacity[agents]
        self.position[agents] = (position + 1) % capacity
        self.size[agents] = np.minimum(self.size[agents] + 1, capacity)

    def sample(
        self, agents: np.ndarray, batch_size: int, rngs: Sequence[np.random.Generator]
    ) -> Batch:
        """``batch_size`` uniform draws (with replacement) from each listed agent's ring.

        ``rngs`` is indexed by agent, so only the listed agents' generators advance.
        """
        index = np.empty((len(agents), batch_size), dtype=np.int64)
        for row, agent in enumerate(agents):
            size = self.size[agent]
            if size == 0:
                raise ValueError(f"agent {agent} has an empty replay buffer")
            index[row] = rngs[agent].integers(0, size, size=batch_size)
        index += self.offset[agents][:, None]
        return Batch(
            obs=self.obs[index],
            actions=self.actions[index],
            rewards=self.rewards[index],
            next_obs=self.next_obs[index],
            terminated=self.terminated[index],
        )

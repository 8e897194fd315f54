"""Experience replay for a population of agents: one preallocated numpy ring per member.

Members join and leave a population at any tick (``agents.population``), so
each has its own ring, allocated when it joins and freed when it leaves. A
transition ``(s, a, r, s', terminated)`` is one float32 row of the ring
(``s``, ``s'``, then the action, reward and terminal flag; actions are small
integers, exact in float32), so storing one is one row write per member and
sampling a minibatch is one gather per member into a shared batch array.
Each member samples with its own generator: what one draws never depends on
its neighbours.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

BYTES_PER_TRANSITION_AND_DIM = 8  # obs and next_obs, float32 each
BYTES_PER_TRANSITION = 12  # action, reward and terminated (float32 each)


class Batch(NamedTuple):
    """A sampled minibatch, shaped ``[agents, batch, ...]``."""

    obs: np.ndarray  # float32 [K, B, obs_dim]
    actions: np.ndarray  # float32 [K, B], as stored (small integers, exact)
    rewards: np.ndarray  # float32 [K, B]
    next_obs: np.ndarray  # float32 [K, B, obs_dim]
    terminated: np.ndarray  # float32 [K, B]: 1.0 where the episode truly ended
    rows: np.ndarray  # float32 [K, B, 2 obs_dim + 3]: the rows as stored, which the above view


def replay_bytes(capacities: Sequence[int], obs_dim: int) -> int:
    """Memory the rings of these capacities take."""
    per = obs_dim * BYTES_PER_TRANSITION_AND_DIM + BYTES_PER_TRANSITION
    return int(sum(capacities)) * per


class Ring:
    """One member's ring: ``capacity`` rows, the oldest overwritten first."""

    def __init__(self, capacity: int, obs_dim: int) -> None:
        if capacity <= 0:
            raise ValueError(f"buffer capacity must be positive, got {capacity}")
        self.obs_dim = obs_dim
        self.rows = np.zeros((capacity, 2 * obs_dim + 3), dtype=np.float32)
        self.position = 0  # next row to write
        self.size = 0

    @property
    def capacity(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> np.ndarray:
        """The stored rows' ``obs``, ``next_obs``, ``actions``, ``rewards`` or
        ``terminated``, in row order (a view)."""
        d = self.obs_dim
        where = {"obs": slice(0, d), "next_obs": slice(d, 2 * d), "actions": 2 * d,
                 "rewards": 2 * d + 1, "terminated": 2 * d + 2}[name]  # fmt: skip
        return self.rows[:, where]

    def copy(self) -> Ring:
        twin = Ring.__new__(Ring)
        twin.obs_dim, twin.rows = self.obs_dim, self.rows.copy()
        twin.position, twin.size = self.position, self.size
        return twin


class ReplayRing:
    """The rings of a population's members, by member id.

    ``ReplayRing(capacities, obs_dim)`` starts with members 0..n-1; ``join``
    and ``leave`` add and free one. ``size[k]`` is member k's stored count
    (0 once it has left). ``terminated`` is stored, not ``done``: a time-limit
    truncation is not a terminal state, so the TD target still bootstraps from
    ``s'`` there.
    """

    def __init__(self, capacities: Sequence[int], obs_dim: int) -> None:
        self.obs_dim = obs_dim
        self.rings: dict[int, Ring] = {}
        self.size = np.zeros(0, dtype=np.int64)
        for member, capacity in enumerate(capacities):
            self.join(member, int(capacity))

    def join(self, member: int, capacity: int, ring: Ring | None = None) -> None:
        """Member ``member`` gets a ring: an empty one of ``capacity`` rows, or ``ring``."""
        ring = ring if ring is not None else Ring(capacity, self.obs_dim)
        if member >= len(self.size):
            self.size = np.concatenate([self.size, np.zeros(member + 1 - len(self.size), np.int64)])
        self.rings[member] = ring
        self.size[member] = ring.size

    def leave(self, member: int) -> None:
        del self.rings[member]
        self.size[member] = 0

    def member(self, member: int) -> Ring:
        return self.rings[member]

    def add(
        self,
        agents: np.ndarray,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> None:
        """Store one transition for each member in ``agents`` (rows aligned)."""
        count = len(agents)
        rows = np.empty((count, 2 * self.obs_dim + 3), dtype=np.float32)
        d = self.obs_dim
        rows[:, :d], rows[:, d : 2 * d] = obs, next_obs
        rows[:, 2 * d], rows[:, 2 * d + 1], rows[:, 2 * d + 2] = actions, rewards, terminated
        sizes = []
        for row, agent in enumerate(agents.tolist()):
            ring = self.rings[agent]
            capacity = ring.capacity
            ring.rows[ring.position] = rows[row]
            ring.position = (ring.position + 1) % capacity
            ring.size = min(ring.size + 1, capacity)
            sizes.append(ring.size)
        self.size[agents] = sizes

    def sample(
        self,
        agents: np.ndarray,
        batch_size: int,
        rngs: Sequence[np.random.Generator] | Mapping[int, np.random.Generator],
    ) -> Batch:
        """``batch_size`` uniform draws (with replacement) from each listed member's ring.

        ``rngs`` is indexed by member, so only the listed members' generators advance.
        """
        d = self.obs_dim
        rows = np.empty((len(agents), batch_size, 2 * d + 3), dtype=np.float32)
        for row, agent in enumerate(agents.tolist()):
            ring = self.rings[agent]
            if ring.size == 0:
                raise ValueError(f"agent {agent} has an empty replay buffer")
            index = rngs[agent].integers(0, ring.size, size=batch_size)
            np.take(ring.rows, index, axis=0, out=rows[row])
        return Batch(
            obs=rows[:, :, :d],
            actions=rows[:, :, 2 * d],
            rewards=rows[:, :, 2 * d + 1],
            next_obs=rows[:, :, d : 2 * d],
            terminated=rows[:, :, 2 * d + 2],
            rows=rows,
        )

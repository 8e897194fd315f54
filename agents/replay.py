"""Experience replay for a population of agents: one preallocated numpy ring per member.

Members join and leave a population at any tick (``agents.population``), so
each has its own ring, allocated when it joins and freed when it leaves. A
transition ``(s, a, r, s', terminated)`` is one float32 row of the ring
(``s``, ``s'``, then the action, reward and terminal flag; actions are small
integers, exact in float32), so storing one is one row write per member and
sampling a minibatch is one gather per member into a shared batch array.
Each member samples with its own generator: what one draws never depends on
its neighbours. The draws and the gather are one compiled pass per call
(``agents.kernels.sample_rows``), which reaches each member's generator and
ring by their addresses (``Generators``, ``ReplayRing.address``).
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterable, Sequence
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


class Generators(NamedTuple):
    """Members' numpy generators as compiled code draws from them, by member id: the
    address of each one's bit-generator state and of its ``next_double`` and
    ``next_uint32`` functions (numpy's ``BitGenerator.ctypes``; uint64 each, 0 where
    no member). A draw through them is the Generator's own draw and advances its
    state; whoever builds one keeps the Generator objects alive while it is used."""

    state: np.ndarray
    next_double: np.ndarray
    next_uint32: np.ndarray

    @classmethod
    def of(cls, rngs: Iterable[np.random.Generator]) -> Generators:
        """The table of these generators, member i the i-th."""
        rows = [generator_addresses(rng) for rng in rngs]
        columns = np.array(rows, dtype=np.uint64).reshape(len(rows), 3).T
        return cls(*(np.ascontiguousarray(column) for column in columns))


def generator_addresses(rng: np.random.Generator) -> tuple[int, int, int]:
    """``(state, next_double, next_uint32)``: where compiled code finds ``rng``'s bit generator."""
    interface = rng.bit_generator.ctypes
    functions = (ctypes.cast(f, ctypes.c_void_p).value for f in
                 (interface.next_double, interface.next_uint32))  # fmt: skip
    return (interface.state_address, *functions)  # type: ignore[return-value]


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
    and ``leave`` add and free one. ``size[k]`` is member k's stored count (0
    once it has left) and ``position[k]`` the row it writes next. ``terminated``
    is stored, not ``done``: a time-limit truncation is not a terminal state, so
    the TD target still bootstraps from ``s'`` there. ``address[k]`` and
    ``capacity[k]`` are where member k's rows are and how many, for the compiled
    passes: set when it joins, 0 once it has left (a ring's rows array is made
    once and never replaced).
    """

    def __init__(self, capacities: Iterable[int], obs_dim: int) -> None:
        self.obs_dim = obs_dim
        self.rings: dict[int, Ring] = {}
        self.size = np.zeros(0, dtype=np.int64)
        self.capacity = np.zeros(0, dtype=np.int64)
        self.position = np.zeros(0, dtype=np.int64)
        self.address = np.zeros(0, dtype=np.uint64)
        for member, capacity in enumerate(capacities):
            self.join(member, int(capacity))

    def __getstate__(self) -> None:
        raise TypeError("a ReplayRing holds its rings' addresses and cannot be pickled or "
                        "copied; copy a member's ring (member(k).copy()) instead")  # fmt: skip

    def join(self, member: int, capacity: int, ring: Ring | None = None) -> None:
        """Member ``member`` gets a ring: an empty one of ``capacity`` rows, or ``ring``."""
        ring = ring if ring is not None else Ring(capacity, self.obs_dim)
        rows = ring.rows
        if (rows.dtype != np.float32 or not rows.flags.c_contiguous
                or rows.shape[1:] != (2 * self.obs_dim + 3,) or len(rows) > 2**32):  # fmt: skip
            raise ValueError(f"member {member}'s ring is not {2 * self.obs_dim + 3} float32 "
                             f"columns in one block of at most 2**32 rows")  # fmt: skip
        if member >= len(self.size):
            grow = member + 1 - len(self.size)
            for name in ("size", "capacity", "position", "address"):
                column = getattr(self, name)
                setattr(self, name, np.concatenate([column, np.zeros(grow, column.dtype)]))
        self.rings[member] = ring
        self.size[member], self.capacity[member] = ring.size, len(rows)
        self.position[member], self.address[member] = ring.position, rows.ctypes.data

    def leave(self, member: int) -> None:
        del self.rings[member]
        for column in (self.size, self.capacity, self.position, self.address):
            column[member] = 0

    def member(self, member: int) -> Ring:
        """Member ``member``'s ring, its position and size brought up to date (while a
        member is in, ``position`` and ``size`` here are what ``add`` moves)."""
        ring = self.rings[member]
        ring.position, ring.size = int(self.position[member]), int(self.size[member])
        return ring

    def add(
        self,
        agents: np.ndarray,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> None:
        """Store one transition for each member in ``agents`` (rows aligned), in one
        compiled pass (``agents.kernels.add_rows``)."""
        from agents.kernels import add_rows

        agents = np.asarray(agents, dtype=np.int64)
        count, d = len(agents), self.obs_dim
        columns = [np.ascontiguousarray(values, dtype=np.float32)
                   for values in (obs, actions, rewards, next_obs, terminated)]  # fmt: skip
        shapes = ((count, d), (count,), (count,), (count, d), (count,))
        if tuple(values.shape for values in columns) != shapes:
            shape, got = next((shape, values.shape)
                              for values, shape in zip(columns, shapes, strict=True)
                              if values.shape != shape)  # fmt: skip
            raise ValueError(f"replay add: expected an array of shape {shape}, got {got}")
        add_rows(agents, *columns, self.address, self.capacity, self.position, self.size)

    def sample_problem(self, agents: np.ndarray, generators: Generators) -> str | None:
        """Why these members cannot be sampled (one has no ring, no stored transition or
        no generator), or None: the rule ``sample`` and ``agents.kernels.learn_group``
        both keep."""
        agents = np.asarray(agents, dtype=np.int64)
        if len(agents) and not 0 <= agents.min() <= agents.max() < len(self.size):
            return f"replay sample: agents {agents.tolist()} do not all have a ring"
        stored = self.size[agents]
        if not stored.all():
            return f"agent {agents[stored == 0][0]} has an empty replay buffer"
        given = generators.state
        if len(agents) and (agents.max() >= len(given) or not given[agents].all()):
            return (f"replay sample: agents {agents.tolist()} are not all in the "
                    f"{len(given)} generators given")  # fmt: skip
        return None

    def sample(self, agents: np.ndarray, batch_size: int, generators: Generators) -> Batch:
        """``batch_size`` uniform draws (with replacement) from each listed member's ring,
        by its own generator (``generators``, by member id): for each, what
        ``np.take(rows, rng.integers(0, size, size=batch_size), axis=0)`` gives. Only
        the listed members' generators advance."""
        from agents.kernels import sample_rows

        agents = np.asarray(agents, dtype=np.int64)
        problem = self.sample_problem(agents, generators)
        if problem:
            raise ValueError(problem)
        d = self.obs_dim
        rows = np.empty((len(agents), batch_size, 2 * d + 3), dtype=np.float32)
        sample_rows(agents, generators.state, generators.next_uint32, self.address,
                    self.capacity, self.size, rows)  # fmt: skip
        return Batch(
            obs=rows[:, :, :d],
            actions=rows[:, :, 2 * d],
            rewards=rows[:, :, 2 * d + 1],
            next_obs=rows[:, :, d : 2 * d],
            terminated=rows[:, :, 2 * d + 2],
            rows=rows,
        )

"""Deep Q-learning with experience replay and a target network; Double DQN by a flag.

Follows Gülsøy, Kancharla and Diallo & Chupik (Algorithm 1 of each): an epsilon-greedy
behaviour policy, transitions stored in a replay ring, one gradient step on a
uniform minibatch every ``train_every`` env steps once ``learning_starts``
transitions are stored, and a target network moved towards the online one by
Polyak averaging every ``target_update_interval`` env steps (``tau = 1`` is
the hard copy "every C steps reset Q^ = Q"; the defaults, ``tau = 1e-3`` every
4 steps, are the soft update Gülsøy's code base and Diallo & Chupik's DDQN use).

``double = True`` is Double DQN (van Hasselt 2015, Powered Landing, Diallo & Chupik): the online
network picks the next action and the target network evaluates it.

The trainer runs a *population*: K agents stepped together, their networks
stacked (``agents.nets``). ``train`` is the population of one. Every agent has
its own seed, generators, environment and replay ring, so an agent's
trajectory depends only on its own config and seed.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch

from agents.base import Budget, EnvSpec, Reporter, RunResult
from agents.config import build_config, check_range, config_to_dict
from agents.nets import StackedAdam, StackedMLP
from agents.population import FinishCallback, train_together
from agents.replay import Generators, ReplayRing, Ring, generator_addresses, replay_bytes
from agents.schedules import EpsilonSchedule
from agents.validation import ConfigError, is_integer, is_number, show

# What the stacked learner keeps per network parameter (``_Group``): float32
# weights, their gradient, Adam's two moments and the target network's copy.
BYTES_PER_PARAMETER = 5 * 4
# Activations of one gradient step held at once, each ``batch x layer width``
# float32 per layer: the online forward pass (kept for the backward pass), the
# target network's forward pass and the backward pass's gradients.
ACTIVATION_COPIES = 3


@dataclass(frozen=True)
class DQNConfig:
    """Hyperparameters of DQN / Double DQN. Defaults follow Gülsøy."""

    lr: float = 1e-4
    """Adam learning rate (Gülsøy's default 1e-4)."""
    optimizer_lr: float | None = None
    """The learning rate Adam actually uses; None: ``lr``. Set, it reproduces code
    whose optimizer reads a constant while its ``lr`` is searched and recorded
    (Diallo & Chupik's likely template: 5e-4 whatever their grid's lr)."""
    gamma: float = 0.99
    """Discount factor."""
    batch_size: int = 64
    """Transitions per gradient step."""
    hidden_size: int = 64
    """Width of every hidden layer."""
    layers: int = 2
    """Number of hidden layers (Gülsøy: a 3-layer MLP, i.e. 2 hidden)."""
    hidden_sizes: tuple[int, ...] = ()
    """Explicit hidden widths; when set, overrides hidden_size x layers (Kancharla: 125, 100)."""
    buffer_size: int = 100_000
    """Replay capacity in transitions; the oldest are overwritten."""
    learning_starts: int = 1_000
    """Transitions stored before the first gradient step (at least one batch)."""
    train_every: int = 4
    """Env steps between gradient steps (Gülsøy: every 4 steps)."""
    target_update_interval: int = 4
    """Env steps between target-network updates."""
    tau: float = 1e-3
    """Polyak factor of each target update; 1.0 is a hard copy."""
    double: bool = False
    """Double DQN target: online network selects, target network evaluates."""
    loss: Literal["mse", "huber"] = "mse"
    """TD loss: squared error (the seeds) or Huber (smooth L1)."""
    epsilon_schedule: Literal["exponential", "linear"] = "exponential"
    """exponential: x epsilon_decay per episode; linear: over epsilon_decay_steps env steps."""
    epsilon_start: float = 1.0
    """Initial exploration rate."""
    epsilon_min: float = 0.01
    """Exploration floor."""
    epsilon_decay: float = 0.995
    """Per-episode factor of the exponential schedule (Gülsøy, Kancharla)."""
    epsilon_decay_steps: int = 100_000
    """Env steps of the linear schedule."""

    def __post_init__(self) -> None:
        check_range("lr", self.lr, 0.0, low_open=True)
        if self.optimizer_lr is not None:
            check_range("optimizer_lr", self.optimizer_lr, 0.0, low_open=True)
        check_range("gamma", self.gamma, 0.0, 1.0)
        for key in (
            "batch_size",
            "hidden_size",
            "layers",
            "buffer_size",
            "train_every",
            "target_update_interval",
            "epsilon_decay_steps",
        ):
            check_range(key, getattr(self, key), 1)
        check_range("learning_starts", self.learning_starts, 0)
        check_range("tau", self.tau, 0.0, 1.0, low_open=True)
        for key in ("epsilon_start", "epsilon_min"):
            check_range(key, getattr(self, key), 0.0, 1.0)
        check_range("epsilon_decay", self.epsilon_decay, 0.0, 1.0, low_open=True)
        if any(width < 1 for width in self.hidden_sizes):
            raise ConfigError("hidden_sizes", f"widths must be positive, got {self.hidden_sizes}")
        if self.buffer_size < self.batch_size:
            raise ConfigError(
                "buffer_size",
                f"must hold at least one batch ({self.batch_size}), got {self.buffer_size}",
            )

    @property
    def adam_lr(self) -> float:
        """The learning rate the optimizer steps with (``optimizer_lr``, else ``lr``)."""
        return self.lr if self.optimizer_lr is None else self.optimizer_lr

    def network_sizes(self, obs_dim: int, n_actions: int) -> tuple[int, ...]:
        hidden = self.hidden_sizes or (self.hidden_size,) * self.layers
        return (obs_dim, *hidden, n_actions)

    def parameter_count(self, obs_dim: int, n_actions: int) -> int:
        """Weights and biases of one Q-network (``StackedMLP.num_params``), counted
        without building ``network_sizes``: a config may ask for a billion layers."""
        if self.hidden_sizes:
            sizes = self.network_sizes(obs_dim, n_actions)
            return sum(a * b + b for a, b in pairwise(sizes))
        width = self.hidden_size
        hidden_to_hidden = (self.layers - 1) * (width * width + width)
        return obs_dim * width + width + hidden_to_hidden + width * n_actions + n_actions

    def memory_parts(self, obs_dim: int, n_actions: int) -> dict[str, int]:
        """Bytes one agent allocates, by part: its replay ring, its networks (with
        their gradient and Adam state) and one minibatch with its activations."""
        widths = sum(self.hidden_sizes) or self.hidden_size * self.layers
        activations = self.batch_size * (obs_dim + widths + n_actions) * 4 * ACTIVATION_COPIES
        return {
            "replay buffer": replay_bytes([self.buffer_size], obs_dim),
            "networks": self.parameter_count(obs_dim, n_actions) * BYTES_PER_PARAMETER,
            "batch": replay_bytes([self.batch_size], obs_dim) + activations,
        }

    def epsilon(self) -> EpsilonSchedule:
        return EpsilonSchedule(
            self.epsilon_schedule,
            self.epsilon_start,
            self.epsilon_min,
            self.epsilon_decay,
            self.epsilon_decay_steps,
        )


class GreedyQPolicy:
    """The greedy policy of one trained Q-network."""

    def __init__(self, net: StackedMLP, params: np.ndarray | torch.Tensor) -> None:
        self.net = net
        if isinstance(params, torch.Tensor):
            params = params.detach().numpy()
        self.params = np.array(params, dtype=np.float32)  # [1, P], a copy
        self.layers = net.views(self.params)

    def q_values(self, observations: np.ndarray) -> np.ndarray:
        x = np.asarray(observations, dtype=np.float32)[None]
        return self.net.forward(self.layers, x)[0]

    def act(self, observations: np.ndarray) -> np.ndarray:
        return self.q_values(observations).argmax(axis=1)


def policy_from_weights(
    config: DQNConfig, state: dict[str, torch.Tensor], obs_dim: int, n_actions: int
) -> GreedyQPolicy:
    """Rebuild the greedy policy of a trial from its saved ``weights.pt``."""
    net = StackedMLP(config.network_sizes(obs_dim, n_actions))
    return GreedyQPolicy(net, net.load_state_dict(state))


def load_policy(config: DQNConfig, weights: dict[str, torch.Tensor], env: EnvSpec,
                seed: int) -> GreedyQPolicy:  # fmt: skip
    return policy_from_weights(config, weights, *env.dims())


def train(
    config: DQNConfig,
    env: EnvSpec,
    seed: int,
    budget: Budget,
    reporter: Reporter | None = None,
) -> RunResult:
    """Train one agent: a population of one."""
    return train_population([config], [seed], env, budget, [reporter])[0]


def train_population(
    configs: Sequence[DQNConfig],
    seeds: Sequence[int],
    env: EnvSpec,
    budget: Budget,
    reporters: Sequence[Reporter | None] | None = None,
    on_finish: FinishCallback | None = None,
) -> list[RunResult]:
    """Train K agents at once from the first tick; agent k gets ``configs[k]`` and
    ``seeds[k]``. An agent that stops (budget, early stop, pruning, divergence)
    leaves at once and ``on_finish(k, result)`` is called, while the others go on."""
    learner = DQNLearner(env)
    try:
        return train_together(learner, configs, seeds, env, budget, reporters, on_finish)
    finally:  # a run that raised (Ctrl-C in a notebook) puts the thread's mode back too
        learner._flush_while_members(holding=False)


class _Group:
    """The members of a population that share a network shape and batch size.

    ``members`` are member ids, ascending; row i of every stacked array belongs
    to ``members[i]``. Members are appended as they join and their rows removed
    as they leave, so the batched work follows the group's size. The weights,
    their gradient and the target weights are each one ``[K, P]`` torch tensor
    and a numpy array over the same memory: numpy for the forward and backward
    passes, torch for Adam and the target update.
    """

    def __init__(self, sizes, batch_size) -> None:
        self.key = (sizes, batch_size)
        self.members = np.zeros(0, dtype=np.int64)
        self.net, self.batch_size = StackedMLP(sizes), batch_size
        empty = torch.zeros((0, self.net.num_params))
        self.optimizer = StackedAdam(empty, torch.zeros_like(empty), [])
        self.target = empty.clone()
        self.gamma = np.zeros(0, dtype=np.float32)
        self.tau = np.zeros(0, dtype=np.float32)
        self.huber = np.zeros(0, dtype=bool)
        self.double = np.zeros((0, 1), dtype=bool)
        self._bind()

    def _bind(self) -> None:
        # Views, made once per membership: in-place updates show through them.
        self.online = self.optimizer.params.numpy()
        self.grad = self.optimizer.grad.numpy()
        self.target_array = self.target.numpy()
        self.moments = (self.optimizer.exp_avg.numpy(), self.optimizer.exp_avg_sq.numpy())
        self.online_layers = self.net.views(self.online)
        self.grad_layers = self.net.views(self.grad)
        self.target_layers = self.net.views(self.target_array)
        self.any_double = bool(self.double.any())

    def add(self, member: int, config: DQNConfig, state: _NetState) -> None:
        """A row for ``member``, in id order: the last one for a new id (ids given
        out only grow), else moved into place (a member put back by
        ``DQNLearner.inherit``)."""
        self.members = np.append(self.members, member)
        params = torch.cat([self.optimizer.params, state.params])
        self.optimizer = self.optimizer.append(params, torch.zeros_like(params), config.adam_lr,
                                               state.exp_avg, state.exp_avg_sq,
                                               state.adam_steps)  # fmt: skip
        self.target = torch.cat([self.target, state.target])
        for name, value, dtype in (("gamma", config.gamma, np.float32),
                                   ("tau", config.tau, np.float32),
                                   ("huber", config.loss == "huber", bool),
                                   ("double", config.double, bool)):  # fmt: skip
            column = getattr(self, name)  # gamma, tau and huber [K], double [K, 1]
            setattr(self, name, np.append(column, np.full((1,) * column.ndim, value, dtype), 0))
        if len(self.members) > 1 and member < self.members[-2]:
            self._take(np.argsort(self.members, kind="stable"))
        else:
            self._bind()

    def state(self, member: int) -> _NetState:
        """``member``'s networks and optimizer state, copied."""
        row = int(self.rows(np.array([member]))[0])
        pick = slice(row, row + 1)
        opt = self.optimizer
        return _NetState(opt.params[pick].clone(), self.target[pick].clone(),
                         opt.exp_avg[pick].clone(), opt.exp_avg_sq[pick].clone(),
                         int(opt.steps[row]))  # fmt: skip

    def rows(self, agents: np.ndarray) -> np.ndarray:
        """The rows of these members (ascending, each once): all of them where as many."""
        if len(agents) == len(self.members):
            return np.arange(len(self.members))
        return np.searchsorted(self.members, agents)

    def learn(self, due: np.ndarray, replay: ReplayRing, generators: Generators) -> np.ndarray:
        """One gradient step for each agent in ``due`` (int64, ascending); returns their
        TD losses.

        One compiled call for the group (``agents.kernels.learn_group``): each due
        agent's minibatch, Adam step count, forward passes, TD errors, backward pass,
        Adam step and loss, the same arithmetic as :meth:`reference_learn`'s numpy
        passes. A diverging agent overflows to inf and NaN here without a warning:
        its non-finite loss is what stops it (``record_losses``)."""
        from agents.kernels import learn_group

        losses = np.empty(len(due), dtype=np.float32)
        opt = self.optimizer
        unsampled = learn_group(self.members, due, generators.state, generators.next_uint32,
                                replay.address, replay.capacity, replay.size, self.net.table,
                                self.online, self.target_array, self.grad, *self.moments,
                                self.batch_size, replay.obs_dim, self.gamma, self.huber,
                                self.double[:, 0], opt.lr, opt.steps, *opt.corrections(),
                                *opt.scalars(), losses)  # fmt: skip
        if unsampled >= 0:
            stray = due[unsampled]
            if stray not in self.members:
                raise ValueError(f"member {stray} is not in this shape group")
            raise ValueError(replay.sample_problem(due, generators))
        return losses

    def reference_learn(self, due: np.ndarray, replay: ReplayRing,
                        generators: Generators) -> np.ndarray:  # fmt: skip
        """:meth:`learn` written as numpy passes, one step after another (``StackedMLP``'s
        forward and backward, :func:`next_state_value`, :func:`td_loss`, ``StackedAdam``):
        the arithmetic the compiled pass is held to, bit for bit, by the tests."""
        with np.errstate(over="ignore", invalid="ignore"):
            return self._reference_learn(due, replay, generators)

    def _reference_learn(self, due: np.ndarray, replay: ReplayRing,
                         generators: Generators) -> np.ndarray:  # fmt: skip
        batch = replay.sample(due, self.batch_size, generators)
        whole = len(due) == len(self.members)
        rows = slice(None) if whole else self.rows(due)
        if whole:
            online, target, grads = self.online_layers, self.target_layers, self.grad_layers
        else:
            online = self.net.views(self.online[rows])
            target = self.net.views(self.target_array[rows])
            grad = np.empty((len(due), self.net.num_params), dtype=np.float32)
            grads = self.net.views(grad)
        outputs = self.net.activations(online, batch.obs)
        q_next = self.net.forward(target, batch.next_obs)
        best_next = next_state_value(q_next)
        if self.any_double:
            online_next = self.net.forward(online, batch.next_obs)
            best_next = np.where(
                self.double[rows], next_state_value(q_next, online_next), best_next
            )
        per_agent, grad_q = td_loss(outputs[-1], batch.actions, batch.rewards, batch.terminated,
                                    best_next, self.gamma[rows], self.huber[rows])  # fmt: skip
        self.net.backward(online, outputs, grad_q, grads)
        if whole:
            self.optimizer.step()
        else:
            self.grad[rows] = grad  # only the due agents' rows are read
            self.optimizer.step(np.isin(self.members, due))
        return per_agent

    def update_target(self, agents: np.ndarray) -> None:
        """Polyak step ``target <- target + tau * (online - target)`` for these agents: one
        compiled pass (``agents.kernels.polyak_rows``), torch's ``lerp_`` bit for bit."""
        from agents.kernels import polyak_rows

        polyak_rows(self.target_array, self.online, self.rows(agents), self.tau)

    def snapshot(self, agent: int) -> tuple[np.ndarray, dict[str, torch.Tensor]]:
        """Agent ``agent``'s online weights: a ``[1, P]`` copy and a state_dict."""
        row = int(self.rows(np.array([agent]))[0])
        return self.online[row : row + 1].copy(), self.net.state_dict(self.online, row)

    def drop(self, agents: np.ndarray) -> None:
        """Remove members that left from every stacked array."""
        self._take(np.flatnonzero(~np.isin(self.members, agents)))

    def _take(self, rows: np.ndarray) -> None:
        """Keep only these rows of every stacked array, in this order."""
        self.members = self.members[rows]
        keep = torch.as_tensor(rows, dtype=torch.int64)
        params = self.optimizer.params[keep]
        self.optimizer = self.optimizer.keep(rows, params, torch.zeros_like(params))
        self.target = self.target[keep]
        for name in ("gamma", "tau", "huber", "double"):
            setattr(self, name, getattr(self, name)[rows])
        self._bind()


@dataclass
class _NetState:
    """One member's networks and Adam state, each ``[1, P]``."""

    params: torch.Tensor
    target: torch.Tensor
    exp_avg: torch.Tensor
    exp_avg_sq: torch.Tensor
    adam_steps: int


@dataclass
class DQNMemberState:
    """Everything that makes one DQN member what it is (``DQNLearner.export_member``):
    its config, networks and Adam moments, its generator, its replay memory, its
    exploration state and counters. Plain data: it can be pickled or copied."""

    config: DQNConfig
    nets: _NetState
    rng: dict
    ring: Ring
    epsilon: float
    steps: int
    episodes: int
    loss_sum: float
    loss_count: int
    diverged: bool

    def to_plain(self) -> dict[str, Any]:
        """This state as dicts, lists, numbers and tensors (``from_plain`` reads it)."""
        nets, ring = self.nets, self.ring
        return {"config": config_to_dict(self.config),
                "nets": {"params": nets.params, "target": nets.target, "exp_avg": nets.exp_avg,
                         "exp_avg_sq": nets.exp_avg_sq, "adam_steps": nets.adam_steps},
                "rng": self.rng,
                "ring": {"rows": torch.from_numpy(ring.rows[: ring.size].copy()),
                         "capacity": ring.capacity, "position": ring.position},
                "epsilon": self.epsilon, "steps": self.steps, "episodes": self.episodes,
                "loss_sum": self.loss_sum, "loss_count": self.loss_count,
                "diverged": self.diverged}  # fmt: skip

    @classmethod
    def from_plain(cls, plain: Any, obs_dim: int, n_actions: int,
                   config: DQNConfig | None = None) -> DQNMemberState:  # fmt: skip
        """A state back from ``to_plain``, for an env of ``obs_dim`` and ``n_actions``;
        ValueError naming the first thing that is not as ``to_plain`` writes it (its
        config's values, the replay memory's capacity, position and rows, every
        tensor's dtype and shape as its config's networks need them, the generator,
        the counters), or, with ``config``, not a state of a member training with
        ``config``. Checked before anything sized by the file is allocated."""
        if not isinstance(plain, Mapping) or set(plain) != set(_PLAIN_KEYS):
            got = ", ".join(sorted(map(str, plain))) if isinstance(plain, Mapping) else None
            raise ValueError(f"expected a member's state of {', '.join(_PLAIN_KEYS)}, got "
                             f"{got or type(plain).__name__}")  # fmt: skip
        own = _config_from_plain(plain["config"])
        if config is not None and own != config:
            changed = "; ".join(f"{f.name}: {show(getattr(own, f.name))}, expected "
                                f"{show(getattr(config, f.name))}"
                                for f in dataclasses.fields(DQNConfig)
                                if getattr(own, f.name) != getattr(config, f.name))  # fmt: skip
            raise ValueError(f"config: not the one it trains with ({changed})")
        saved = _saved_ring(plain["ring"], own.buffer_size, obs_dim)
        nets = plain["nets"]
        if not isinstance(nets, Mapping) or set(nets) != {*_NET_TENSORS, "adam_steps"}:
            raise ValueError(f"nets: expected {', '.join(_NET_TENSORS)} and adam_steps")
        shape = (1, own.parameter_count(obs_dim, n_actions))
        for name in _NET_TENSORS:
            problem = _tensor_problem(nets[name], shape)
            if problem:
                raise ValueError(f"nets: {name}: {problem}")
        _check_counter("nets: adam_steps", nets["adam_steps"])
        try:
            probe = np.random.default_rng()
            probe.bit_generator.state = plain["rng"]
            same = probe.bit_generator.state == plain["rng"]
        except (TypeError, ValueError, KeyError, OverflowError) as error:
            raise ValueError(f"rng: not a PCG64 generator's state ({error})") from None
        if not same:
            raise ValueError("rng: not a PCG64 generator's state (not as numpy gives it back)")
        epsilon = plain["epsilon"]
        if not is_number(epsilon) or not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon: expected a number in 0..1, got {show(epsilon)}")
        for name in ("steps", "episodes", "loss_count"):
            _check_counter(name, plain[name])
        if not is_number(plain["loss_sum"]) or not math.isfinite(plain["loss_sum"]):
            raise ValueError(f"loss_sum: expected a finite number, got {show(plain['loss_sum'])}")
        if not isinstance(plain["diverged"], bool):
            raise ValueError(f"diverged: expected true or false, got {show(plain['diverged'])}")
        ring = Ring(own.buffer_size, obs_dim)  # all checked: now its rows are allocated
        ring.size, ring.position = len(saved["rows"]), saved["position"]
        ring.rows[: ring.size] = saved["rows"].numpy()
        return cls(own,
                   _NetState(nets["params"], nets["target"], nets["exp_avg"],
                             nets["exp_avg_sq"], nets["adam_steps"]),
                   plain["rng"], ring, float(epsilon), plain["steps"], plain["episodes"],
                   float(plain["loss_sum"]), plain["loss_count"], plain["diverged"])  # fmt: skip


# What ``DQNMemberState.to_plain`` writes, and its networks' tensors.
_PLAIN_KEYS = ("config", "nets", "rng", "ring", "epsilon", "steps", "episodes", "loss_sum",
               "loss_count", "diverged")  # fmt: skip
_NET_TENSORS = ("params", "target", "exp_avg", "exp_avg_sq")


def _config_from_plain(values: Any) -> DQNConfig:
    """A member's config back from ``config_to_dict``: every field, each validated."""
    names = [f.name for f in dataclasses.fields(DQNConfig)]
    if not isinstance(values, Mapping) or set(values) != set(names):
        raise ValueError(f"config: expected every hyperparameter of DQNConfig ({', '.join(names)})")
    try:
        return build_config(DQNConfig, values)
    except ConfigError as error:
        raise ValueError(f"config: {error}") from None


def _saved_ring(saved: Any, capacity: int, obs_dim: int) -> Mapping[str, Any]:
    """``saved``, a replay ring of ``capacity`` rows as ``to_plain`` writes it: its
    capacity, stored rows and position checked (nothing allocated)."""
    if not isinstance(saved, Mapping) or set(saved) != {"rows", "capacity", "position"}:
        raise ValueError("ring: expected its rows, capacity and position")
    if not is_integer(saved["capacity"]) or saved["capacity"] != capacity:
        raise ValueError(f"ring: capacity: expected {capacity}, its config's buffer_size, got "
                         f"{show(saved['capacity'])}")  # fmt: skip
    rows, width = saved["rows"], 2 * obs_dim + 3
    stored = rows.shape[0] if isinstance(rows, torch.Tensor) and rows.ndim == 2 else capacity
    problem = _tensor_problem(rows, (min(stored, capacity), width))
    if problem:
        raise ValueError(f"ring: rows: {problem} (at most {capacity} rows)")
    position = saved["position"]
    if (stored < capacity and position != stored) or not is_integer(position) or not (
            0 <= position < capacity):  # fmt: skip
        want = f"{stored} after {stored} of {capacity} rows" if stored < capacity else (
            f"a row below {capacity}")  # fmt: skip
        raise ValueError(f"ring: position: expected {want}, got {show(position)}")
    return saved


def _tensor_problem(value: Any, shape: tuple[int, ...]) -> str | None:
    """Why ``value`` is not a plain float32 tensor of ``shape`` on the CPU, or None."""
    if (type(value) is torch.Tensor and value.dtype == torch.float32
            and tuple(value.shape) == shape and value.layout == torch.strided
            and value.device.type == "cpu" and not value.requires_grad):  # fmt: skip
        return None
    got = (f"{str(value.dtype).removeprefix('torch.')} of shape {tuple(value.shape)}"
           if isinstance(value, torch.Tensor) else type(value).__name__)  # fmt: skip
    return f"expected a float32 tensor of shape {shape}, got {got}"


def _check_counter(name: str, value: Any) -> None:
    if not is_integer(value) or not 0 <= value < 2**63:
        raise ValueError(f"{name}: expected a non-negative integer, got {show(value)}")


# Per-member counters and settings of a DQNLearner, indexed by member id.
_COLUMNS = {
    "train_every": np.int64,
    "target_every": np.int64,
    "learn_from": np.int64,
    "linear": bool,
    "epsilon": np.float64,
    "steps": np.int64,
    "episodes": np.int64,
    "loss_sum": np.float64,
    "loss_count": np.int64,
    "is_diverged": bool,
    "in_group": np.int64,  # its group's number
    "joined": bool,  # a member now
    # its group's place in DQNLearner.acting and its row there (agents.kernels.greedy_actions)
    "group_slot": np.int64,
    "group_row": np.int64,
    # where compiled draws find its generator (agents.replay.Generators)
    "rng_state": np.uint64,
    "rng_next_double": np.uint64,
    "rng_next_uint32": np.uint64,
}


def flushing_denormals() -> bool:
    """Whether this thread's float arithmetic flushes denormals to zero now."""
    tiny = np.array([np.finfo(np.float32).smallest_subnormal], dtype=np.float32)
    return bool((tiny * np.float32(1.0))[0] == 0)


# Denormal floats (tiny Adam moments late in training) take a slow path on x86
# (docs/PERFORMANCE.md); flushing them to zero is exact enough and much faster.
# The flag is the thread's FPU mode (``torch.set_flush_denormal``), so numpy's
# and the kernels' arithmetic flush too. A learner sets it while it has members,
# again at every tick it acts and learns (about 0.1 us: another learner of the
# thread may have put its own mode back meanwhile), and puts back the mode it
# found once it is empty, so a process that trained (a notebook, ``sweeper
# train``) keeps its own mode afterwards. (Without the flag the first Adam
# moments of dead units stay denormal instead of zero: measured, 749 of 19,984
# after 50k env steps of 4 agents.)


class DQNLearner:
    """The stacked learner of DQN and Double DQN (``agents.population.StackedLearner``).

    Members that share a network shape and batch size are stacked into one
    ``_Group`` and updated with batched matmuls; each member has its own
    generator (epsilon draws and minibatch indices), its own replay ring and its
    own exploration schedule, so what it learns depends only on its config,
    its seed and its own transitions.
    """

    def __init__(self, env: EnvSpec) -> None:
        probe = env.make()
        try:
            space, obs_space = probe.action_space, probe.observation_space
        finally:
            probe.close()
        # at most 2**32 actions: the compiled draws' bound (agents.kernels.explore)
        if (not isinstance(space, gym.spaces.Discrete) or len(obs_space.shape or ()) != 1
                or space.n > 2**32):  # fmt: skip
            raise ValueError(
                f"DQN needs a flat observation and at most 2**32 discrete actions; {env.id} has "
                f"{obs_space} and {space}"
            )
        self.n_actions, self.obs_dim = int(space.n), int(obs_space.shape[0])
        self.groups: dict[int, _Group] = {}  # by group number
        self.group_numbers: dict[tuple, int] = {}  # (network sizes, batch size) -> number
        self.numbers = itertools.count()
        self.configs: dict[int, DQNConfig] = {}
        self.rngs: dict[int, np.random.Generator] = {}
        self.schedules: dict[int, EpsilonSchedule] = {}
        self.replay = ReplayRing([], self.obs_dim)
        for name, dtype in _COLUMNS.items():
            setattr(self, name, np.zeros(0, dtype=dtype))
        self.mode_found: bool | None = None  # the thread's flush mode before its first member
        self._index_groups()

    def __getstate__(self) -> None:
        raise TypeError("a DQNLearner holds its members' generator and ring addresses and "
                        "cannot be pickled or copied; export_member() gives a member's "
                        "state")  # fmt: skip

    # -- members joining and leaving -------------------------------------------------

    def admit(self, member: int, config: DQNConfig, seed: int) -> None:
        sizes = config.network_sizes(self.obs_dim, self.n_actions)
        params = StackedMLP(sizes).init([torch.Generator().manual_seed(int(seed))])
        nets = _NetState(params, params.clone(), torch.zeros_like(params),
                         torch.zeros_like(params), 0)  # fmt: skip
        ring = Ring(config.buffer_size, self.obs_dim)
        epsilon = config.epsilon().value(0, 0)
        self._join(member, config, nets, np.random.default_rng(int(seed)), ring, epsilon=epsilon)

    def import_member(self, member: int, state: DQNMemberState) -> None:
        rng = np.random.default_rng()
        rng.bit_generator.state = state.rng
        self._join(member, state.config, state.nets, rng, state.ring.copy(),
                   epsilon=state.epsilon, steps=state.steps, episodes=state.episodes,
                   loss_sum=state.loss_sum, loss_count=state.loss_count,
                   is_diverged=state.diverged)  # fmt: skip

    def export_member(self, member: int) -> DQNMemberState:
        group = self.groups[int(self.in_group[member])]
        return DQNMemberState(
            config=self.configs[member], nets=group.state(member),
            rng=self.rngs[member].bit_generator.state, ring=self.replay.member(member).copy(),
            epsilon=float(self.epsilon[member]), steps=int(self.steps[member]),
            episodes=int(self.episodes[member]), loss_sum=float(self.loss_sum[member]),
            loss_count=int(self.loss_count[member]), diverged=bool(self.is_diverged[member]),
        )  # fmt: skip

    def inherit(self, member: int, source: int, changes: dict[str, Any],
                replay: str = "copy") -> None:  # fmt: skip
        """PBT's exploit: ``member`` takes ``source``'s networks, Adam moments,
        exploration state, counters and (``replay`` "copy") replay memory, with its
        config changed by ``changes``; it keeps its own generator, so that it does
        not draw the same exploration and minibatches as ``source`` from here on.
        Changes that would change the network's shape are refused."""
        state, own = self.export_member(source), self.configs[member]
        if "buffer_size" in changes:
            raise ValueError("buffer_size cannot change: it is the replay memory's size")
        if replay == "keep":
            state.ring = self.replay.member(member)
            changes = {**changes, "buffer_size": own.buffer_size}
        state.config = dataclasses.replace(state.config, **changes)
        shape = state.config.network_sizes(self.obs_dim, self.n_actions)
        if shape != own.network_sizes(self.obs_dim, self.n_actions):
            raise ValueError(f"member {member} cannot take weights of shape {shape}")
        state.rng = self.rngs[member].bit_generator.state
        self.release(np.array([member], dtype=np.int64))
        self.import_member(member, state)

    def member_from_plain(self, plain: Any, config: DQNConfig | None = None) -> DQNMemberState:
        """A member's state back from its ``to_plain()``; ValueError naming what is not a
        state of a member of this env (or, with ``config``, of one training with
        ``config``): ``DQNMemberState.from_plain``."""
        return DQNMemberState.from_plain(plain, self.obs_dim, self.n_actions, config)

    def _join(self, member: int, config: DQNConfig, nets: _NetState, rng, ring: Ring,
              **counters) -> None:  # fmt: skip
        if member in self.configs:
            raise ValueError(f"member {member} is already in the population")
        key = (config.network_sizes(self.obs_dim, self.n_actions), config.batch_size)
        if key not in self.group_numbers:
            self.group_numbers[key] = next(self.numbers)
            self.groups[self.group_numbers[key]] = _Group(*key)
        number = self.group_numbers[key]
        self.groups[number].add(member, config, nets)
        self.configs[member] = config
        self.rngs[member], self.schedules[member] = rng, config.epsilon()
        self.replay.join(member, config.buffer_size, ring)
        if member >= len(self.steps):
            grow = max(member + 1, 2 * len(self.steps)) - len(self.steps)
            for name, dtype in _COLUMNS.items():
                setattr(self, name, np.concatenate([getattr(self, name), np.zeros(grow, dtype)]))
        state, next_double, next_uint32 = generator_addresses(rng)
        settings = dict(train_every=config.train_every,
                        target_every=config.target_update_interval,
                        learn_from=max(config.learning_starts, config.batch_size),
                        linear=config.epsilon_schedule == "linear", joined=True, rng_state=state,
                        rng_next_double=next_double, rng_next_uint32=next_uint32)  # fmt: skip
        for name in _COLUMNS:
            getattr(self, name)[member] = {**settings, **counters}.get(name, 0)
        self.in_group[member] = number
        self._index_groups()
        self._flush_while_members()

    def release(self, members: np.ndarray) -> None:
        for number in {int(n) for n in self.in_group[members]}:
            group = self.groups[number]
            group.drop(members)
            if not len(group.members):
                del self.groups[number]
                del self.group_numbers[group.key]
        for k in map(int, members):
            self.replay.leave(k)
            for table in (self.configs, self.rngs, self.schedules):
                del table[k]
        for name in ("rng_state", "rng_next_double", "rng_next_uint32", "joined"):
            getattr(self, name)[members] = 0  # its generator is gone
        self._index_groups()
        self._flush_while_members()

    def _index_groups(self) -> None:
        """``acting``, the table of the groups for the compiled greedy pass, and each
        member's place in it (and whether a member's epsilon is linear in its steps):
        remade whenever a membership changes, as a group's arrays are then made anew."""
        groups, tables, start = [], [], 0
        for slot, group in enumerate(self.groups.values()):
            groups.append((group.online.ctypes.data, *group.online.shape, start,
                           len(group.net.table)))  # fmt: skip
            tables.append(group.net.table)
            start += len(group.net.table)
            self.group_slot[group.members] = slot
            self.group_row[group.members] = np.arange(len(group.members))
        layers = np.concatenate(tables) if tables else np.zeros((0, 4), np.int64)
        self.acting = (np.array(groups, dtype=np.int64).reshape(len(groups), 5), layers)
        self.any_linear = bool((self.linear & self.joined).any())  # whether act updates epsilons

    def _flush_while_members(self, holding: bool | None = None) -> None:
        """Denormals flushed while this learner has members, the thread's mode put
        back once it has none (see the comment above ``DQNLearner``);
        ``holding=False``: no longer, whatever it holds (a run that raised)."""
        holding = bool(self.configs) if holding is None else holding
        if holding and self.mode_found is None:
            self.mode_found = flushing_denormals()
            torch.set_flush_denormal(True)
        elif not holding and self.mode_found is not None:
            torch.set_flush_denormal(self.mode_found)
            self.mode_found = None

    # -- acting and learning ---------------------------------------------------------

    def act(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Epsilon-greedy actions (``members`` ascending): one compiled greedy pass over
        every group's members, then one of the epsilon draws."""
        from agents.kernels import explore, greedy_actions

        torch.set_flush_denormal(True)  # this tick's arithmetic flushes (see above)
        members, obs = self._checked(members, obs)
        actions = np.empty(len(members), dtype=np.int64)
        greedy_actions(members, self.joined, self.group_slot, self.group_row, *self.acting, obs,
                       actions)  # fmt: skip
        if self.any_linear:
            for k in members[self.linear[members]].tolist():
                self.epsilon[k] = self.schedules[k].value(int(self.episodes[k]),
                                                          int(self.steps[k]))  # fmt: skip
        # Each member's own generator, one draw a step (two when it explores).
        explore(members, self.rng_state, self.rng_next_double, self.rng_next_uint32,
                self.epsilon, self.n_actions, actions)  # fmt: skip
        return actions

    def _checked(self, members: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``members`` and ``obs`` as the compiled passes read them (int64, and float32
        ``[len(members), obs_dim]``, contiguous), or ValueError: those passes index
        rows without bounds checks (whether each is a member, they check)."""
        members = np.asarray(members, dtype=np.int64)
        obs = np.ascontiguousarray(obs, dtype=np.float32)
        if obs.shape != (len(members), self.obs_dim):
            raise ValueError(f"expected observations of shape {(len(members), self.obs_dim)}, "
                             f"got {obs.shape}")  # fmt: skip
        return members, obs

    @property
    def generators(self) -> Generators:
        """The members' generators, by member id, for the compiled draws (``self.rngs``
        keeps them alive)."""
        return Generators(self.rng_state, self.rng_next_double, self.rng_next_uint32)

    def observe(self, members, obs, actions, rewards, next_obs, terminated) -> None:
        """Store the tick's transitions, then the gradient steps and target updates due."""
        from agents.kernels import count_step, record_losses

        self.replay.add(members, obs, actions, rewards, next_obs, terminated)
        due, refresh = count_step(members, self.steps, self.train_every, self.target_every,
                                  self.replay.size, self.learn_from)  # fmt: skip
        if not (due.size or refresh.size):  # most ticks: nothing is due
            return
        if len(self.groups) == 1:  # every member is in it: no picking
            parts = [(group, due, refresh) for group in self.groups.values()]
        else:
            due_in, refresh_in = self.in_group[due], self.in_group[refresh]
            parts = [(group, due[due_in == number], refresh[refresh_in == number])
                     for number, group in self.groups.items()]  # fmt: skip
        generators = self.generators
        for group, learners, refreshed in parts:
            if learners.size:
                record_losses(learners, group.learn(learners, self.replay, generators),
                              self.loss_sum, self.loss_count, self.is_diverged)  # fmt: skip
            if refreshed.size:
                group.update_target(refreshed)

    def end_episode(self, member: int) -> float:
        count = self.loss_count[member]
        loss = float(self.loss_sum[member] / count) if count else math.nan
        self.loss_sum[member] = self.loss_count[member] = 0
        self.episodes[member] += 1
        if not self.linear[member]:
            episodes, steps = int(self.episodes[member]), int(self.steps[member])
            self.epsilon[member] = self.schedules[member].value(episodes, steps)
        return loss

    def diverged(self, member: int) -> bool:
        return bool(self.is_diverged[member])

    def exploration(self, member: int) -> float:
        """Epsilon for the member's next step, on either schedule."""
        episodes, steps = int(self.episodes[member]), int(self.steps[member])
        return float(self.schedules[member].value(episodes, steps))

    def policy(self, member: int) -> GreedyQPolicy:
        group = self.groups[int(self.in_group[member])]
        return GreedyQPolicy(group.net, group.snapshot(member)[0])

    def weights(self, member: int) -> dict[str, torch.Tensor]:
        return self.groups[int(self.in_group[member])].snapshot(member)[1]


def next_state_value(
    q_target_next: np.ndarray, q_online_next: np.ndarray | None = None
) -> np.ndarray:
    """Value of the next state from Q-values ``[..., actions]``.

    DQN: ``max_a Q_target(s', a)``. Double DQN (``q_online_next`` given): the
    online network picks ``a* = argmax_a Q_online(s', a)`` and the target
    network evaluates it, ``Q_target(s', a*)``.

    >>> next_state_value(np.array([[1.0, 5.0]]), np.array([[2.0, 0.0]]))
    array([1.])
    """
    if q_online_next is None:
        from agents.kernels import max_over_actions

        flat = q_target_next.reshape(-1, 1, q_target_next.shape[-1])
        return max_over_actions(flat).reshape(q_target_next.shape[:-1])
    chosen = q_online_next.argmax(-1)[..., None]
    return np.take_along_axis(q_target_next, chosen, -1)[..., 0]


def td_loss(q: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminated: np.ndarray,
            next_value: np.ndarray, gamma: np.ndarray, huber: np.ndarray,
            ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Mean TD loss per agent over a ``[K, B]`` batch, and its gradient with respect to
    the Q-values ``q [K, B, actions]`` of the online network.

    The target of draw b is ``r + gamma_k * (1 - terminated) * V(s')``: no
    bootstrapping through a true terminal (a time-limit truncation is stored
    with ``terminated = 0``, so it bootstraps). The loss is the squared error of
    ``q`` at the action taken (``actions``, stored as float32), or Huber (smooth
    L1 with beta 1) for the agents where ``huber [K]`` is set. The arithmetic is
    ``agents.kernels.td_errors``, one compiled pass.

    >>> q = np.zeros((1, 2, 2), dtype=np.float32)
    >>> one = np.ones((1, 2), dtype=np.float32)
    >>> loss, grad = td_loss(q, one * 0, one, one * [0, 1], one * 10, np.float32([0.5]),
    ...                      np.array([False]))
    >>> loss.tolist(), grad[0, :, 0].tolist()  # targets 1 + 0.5 * 10 and 1 (terminal)
    ([18.5], [-6.0, -1.0])
    """
    from agents.kernels import td_errors

    error = np.empty(rewards.shape, dtype=np.float32)
    grad_q = np.empty_like(q)
    td_errors(q, actions, rewards, terminated, next_value, gamma, huber, error, grad_q)
    return td_losses(error, huber), grad_q


def td_losses(error: np.ndarray, huber: np.ndarray) -> np.ndarray:
    """Each agent's mean loss over its TD errors ``error [K, B]``: squared, or Huber
    (smooth L1, beta 1) where ``huber [K]``."""
    squared = _mean_over_last(error * error)
    if not huber.any():
        return squared
    absolute = np.abs(error)
    smooth = _mean_over_last(np.where(absolute < 1.0, 0.5 * error * error, absolute - 0.5))
    return np.where(huber, smooth, squared)


def _mean_over_last(values: np.ndarray) -> np.ndarray:
    """``values.mean(-1)``, bit for bit: numpy's own two ufunc calls (the sum, then the
    division by the count as an ``intp``), without the cost of ``mean``'s wrapper."""
    total = np.add.reduce(values, axis=-1)
    return np.true_divide(total, np.intp(values.shape[-1]), out=total, casting="unsafe")

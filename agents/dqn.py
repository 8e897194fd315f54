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

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import gymnasium as gym
import numpy as np
import torch

from agents.base import Budget, EnvSpec, EpisodeLog, Reporter, RunResult
from agents.config import check_range
from agents.nets import StackedAdam, StackedMLP
from agents.replay import ReplayRing, replay_bytes
from agents.schedules import EpsilonSchedule
from agents.schema import ConfigError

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


FinishCallback = Callable[[int, RunResult], None]


def train_population(
    configs: Sequence[DQNConfig],
    seeds: Sequence[int],
    env: EnvSpec,
    budget: Budget,
    reporters: Sequence[Reporter | None] | None = None,
    on_finish: FinishCallback | None = None,
) -> list[RunResult]:
    """Train K agents at once; agent k gets ``configs[k]`` and ``seeds[k]``.

    Agents that share a network shape and batch size are stacked into one
    group and updated with batched matmuls. An agent that stops (budget,
    early stop, pruning, divergence) leaves its group at once and
    ``on_finish(k, result)`` is called, while the others go on.
    """
    return Population(configs, seeds, env, budget, reporters, on_finish).run()


class _Group:
    """The agents of a population that share a network shape and batch size.

    ``members`` are population indices, ascending; row i of every stacked
    array belongs to ``members[i]``. Finished agents are dropped (rows
    removed), so the batched work shrinks with the group. The weights, their
    gradient and the target weights are each one ``[K, P]`` torch tensor and
    a numpy array over the same memory: numpy for the forward and backward
    passes, torch for Adam and the target update.
    """

    def __init__(self, members, configs, seeds, sizes, batch_size) -> None:
        self.members = np.asarray(members, dtype=np.int64)
        self.net, self.batch_size = StackedMLP(sizes), batch_size
        generators = [torch.Generator().manual_seed(int(seeds[k])) for k in members]
        params = self.net.init(generators)
        mine = [configs[k] for k in members]
        self.optimizer = StackedAdam(params, torch.zeros_like(params), [c.lr for c in mine])
        self.target = params.clone()
        # Denormal floats (tiny Adam moments late in training) take a slow path
        # on x86; flushing them to zero (this thread's FPU flags, so numpy too)
        # is exact enough and much faster.
        torch.set_flush_denormal(True)

        def column(values, dtype=np.float32):
            return np.asarray(values, dtype=dtype)[:, None]

        self.gamma = column([c.gamma for c in mine])
        self.tau = torch.from_numpy(column([c.tau for c in mine]))
        self.huber = column([c.loss == "huber" for c in mine], bool)
        self.double = column([c.double for c in mine], bool)
        self.any_huber = any(c.loss == "huber" for c in mine)
        self.any_double = any(c.double for c in mine)
        self._bind()

    def _bind(self) -> None:
        # Views, made once: in-place updates show through them.
        self.online = self.optimizer.params.numpy()
        self.grad = self.optimizer.grad.numpy()
        self.online_layers = self.net.views(self.online)
        self.grad_layers = self.net.views(self.grad)
        self.target_layers = self.net.views(self.target.numpy())

    def rows(self, agents: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.members, agents)

    def greedy(self, obs: np.ndarray) -> np.ndarray:
        """Greedy actions of all members for their observations ``obs[members]``."""
        x = obs[self.members][:, None, :]
        return self.net.forward(self.online_layers, x).argmax(-1)[:, 0]

    def learn(self, due: np.ndarray, replay: ReplayRing, rngs) -> np.ndarray:
        """One gradient step for each agent in ``due``; returns their TD losses.

        A diverging agent overflows to inf and NaN here without a warning: its
        non-finite loss is what stops it (``record_losses``)."""
        with np.errstate(over="ignore", invalid="ignore"):
            return self._learn(due, replay, rngs)

    def _learn(self, due: np.ndarray, replay: ReplayRing, rngs) -> np.ndarray:
        batch = replay.sample(due, self.batch_size, rngs)
        whole = len(due) == len(self.members)
        rows = slice(None) if whole else self.rows(due)
        if whole:
            online, target, grads = self.online_layers, self.target_layers, self.grad_layers
        else:
            online = self.net.views(self.online[rows])
            target = self.net.views(self.target.numpy()[rows])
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
        target_q = td_target(batch.rewards, batch.terminated, best_next, self.gamma[rows])
        taken = batch.actions[:, :, None]
        q = np.take_along_axis(outputs[-1], taken, 2)[:, :, 0]
        huber = self.huber[rows] if self.any_huber else None
        per_agent, grad_taken = td_loss(q, target_q, huber)
        grad_q = np.zeros_like(outputs[-1])
        np.put_along_axis(grad_q, taken, grad_taken[:, :, None], 2)
        self.net.backward(online, outputs, grad_q, grads)
        if whole:
            self.optimizer.step()
        else:
            self.grad[rows] = grad  # only the due agents' rows are read
            self.optimizer.step(np.isin(self.members, due))
        return per_agent

    @torch.no_grad()
    def update_target(self, agents: np.ndarray) -> None:
        """Polyak step ``target <- target + tau * (online - target)`` for these agents."""
        online = self.optimizer.params
        if len(agents) == len(self.members):
            self.target.lerp_(online, self.tau)
            return
        index = torch.as_tensor(self.rows(agents))
        self.target[index] = torch.lerp(self.target[index], online[index], self.tau[index])

    def snapshot(self, agent: int) -> tuple[np.ndarray, dict[str, torch.Tensor]]:
        """Agent ``agent``'s online weights: a ``[1, P]`` copy and a state_dict."""
        row = int(self.rows(np.array([agent]))[0])
        return self.online[row : row + 1].copy(), self.net.state_dict(self.online, row)

    def drop(self, agents: np.ndarray) -> None:
        """Remove finished agents from every stacked array."""
        keep_mask = ~np.isin(self.members, agents)
        rows = np.flatnonzero(keep_mask)
        self.members = self.members[keep_mask]
        if not len(self.members):
            return
        keep = torch.as_tensor(rows)
        params = self.optimizer.params[keep]
        self.optimizer = self.optimizer.keep(rows, params, torch.zeros_like(params))
        self.target = self.target[keep]
        self.tau = self.tau[keep]
        for name in ("gamma", "huber", "double"):
            setattr(self, name, getattr(self, name)[rows])
        self._bind()


class Population:
    """K agents trained in lockstep: one env step of every live agent per tick.

    ``train_population`` runs one to the end. To look at agents while they train
    (``bench/checkpoints.py`` evaluates them every 100k steps), drive it with
    ``step()`` while ``running``, reading ``steps[k]`` and ``greedy_policy(k)``;
    ``results[k]`` is agent k's ``RunResult`` once it has finished.
    """

    def __init__(self, configs, seeds, env: EnvSpec, budget: Budget, reporters,
                 on_finish: FinishCallback | None = None) -> None:  # fmt: skip
        if len(configs) != len(seeds) or not configs:
            raise ValueError("need one seed per config and at least one config")
        self.configs, self.budget = list(configs), budget
        self.on_finish = on_finish
        self.logs = [EpisodeLog(r) for r in (reporters or [None] * len(configs))]
        self.envs = [env.make() for _ in configs]
        space, obs_space = self.envs[0].action_space, self.envs[0].observation_space
        if not isinstance(space, gym.spaces.Discrete) or len(obs_space.shape or ()) != 1:
            raise ValueError(
                f"DQN needs a flat observation and discrete actions; {env.id} has "
                f"{obs_space} and {space}"
            )
        self.n_actions, obs_dim = int(space.n), int(obs_space.shape[0])

        shapes: dict[tuple, list[int]] = {}
        for k, c in enumerate(configs):
            key = (c.network_sizes(obs_dim, self.n_actions), c.batch_size)
            shapes.setdefault(key, []).append(k)
        self.groups = [
            _Group(members, configs, seeds, sizes, batch)
            for (sizes, batch), members in shapes.items()
        ]
        self.group_of = np.zeros(len(configs), dtype=np.int64)
        for g, group in enumerate(self.groups):
            self.group_of[group.members] = g

        self.rngs = [np.random.default_rng(int(s)) for s in seeds]
        self.replay = ReplayRing([c.buffer_size for c in configs], obs_dim)
        self.train_every = np.array([c.train_every for c in configs])
        self.target_every = np.array([c.target_update_interval for c in configs])
        self.learn_from = np.array([max(c.learning_starts, c.batch_size) for c in configs])
        self.schedules = [c.epsilon() for c in configs]
        self.linear = [c.epsilon_schedule == "linear" for c in configs]
        self.epsilon = np.array([s.value(0, 0) for s in self.schedules])

        self.obs = np.stack(
            [e.reset(seed=int(s))[0] for e, s in zip(self.envs, seeds, strict=True)]
        ).astype(np.float32)
        agents = len(configs)
        self.active = np.ones(agents, dtype=bool)
        self.steps = np.zeros(agents, dtype=np.int64)
        self.episode_return = np.zeros(agents)
        self.loss_sum = np.zeros(agents)
        self.loss_count = np.zeros(agents, dtype=np.int64)
        self.stop_reason: list[str | None] = [None] * agents
        self.diverged = np.zeros(agents, dtype=bool)
        self.start = time.perf_counter()
        self.results: list[RunResult | None] = [None] * agents

    @property
    def running(self) -> bool:
        """Whether any agent is still training."""
        return bool(self.active.any())

    def step(self) -> None:
        """One env step (and its learning) of every agent still training."""
        self.tick(np.flatnonzero(self.active))

    def greedy_policy(self, k: int) -> GreedyQPolicy:
        """Agent ``k``'s greedy policy at its current weights (a copy: training goes on)."""
        group = self.groups[self.group_of[k]]
        params, _ = group.snapshot(int(k))
        return GreedyQPolicy(group.net, params)

    def run(self) -> list[RunResult]:
        while self.running:
            self.step()
        results = [r for r in self.results if r is not None]
        assert len(results) == len(self.configs)
        return results

    def tick(self, live: np.ndarray) -> None:
        actions = self.choose_actions(live)
        agents = len(self.configs)
        rewards = np.zeros(agents, dtype=np.float32)
        terminated = np.zeros(agents, dtype=np.float32)
        ended = np.zeros(agents, dtype=bool)
        next_obs = self.obs.copy()
        reset_obs = {}
        for k in live:
            observation, reward, term, trunc, _ = self.envs[k].step(int(actions[k]))
            next_obs[k] = observation
            rewards[k], terminated[k], ended[k] = reward, term, term or trunc
            if ended[k]:
                reset_obs[k] = self.envs[k].reset()[0]
        self.replay.add(
            live, self.obs[live], actions[live], rewards[live], next_obs[live], terminated[live]
        )
        self.steps[live] += 1
        self.episode_return[live] += rewards[live]

        due = live[
            (self.steps[live] % self.train_every[live] == 0)
            & (self.replay.size[live] >= self.learn_from[live])
        ]
        refresh = live[self.steps[live] % self.target_every[live] == 0]
        for g, group in enumerate(self.groups):
            mine = due[self.group_of[due] == g]
            if mine.size:
                self.record_losses(mine, group.learn(mine, self.replay, self.rngs))
            mine = refresh[self.group_of[refresh] == g]
            if mine.size:
                group.update_target(mine)

        for k, observation in reset_obs.items():
            next_obs[k] = observation
        self.obs = next_obs
        finished = []
        for k in live:
            if ended[k]:
                self.end_episode(k)
            reason = (
                "diverged"
                if self.diverged[k]
                else self.logs[k].after_step(self.budget, int(self.steps[k]), bool(ended[k]))
            )
            if reason is not None:
                self.stop_reason[k] = reason
                finished.append(k)
        if finished:
            self.finish(np.asarray(finished, dtype=np.int64))

    def choose_actions(self, live: np.ndarray) -> np.ndarray:
        """Epsilon-greedy actions; one batched forward pass per group."""
        actions = np.zeros(len(self.configs), dtype=np.int64)
        for group in self.groups:
            if len(group.members):
                actions[group.members] = group.greedy(self.obs)
        for k in live:
            if self.linear[k]:
                self.epsilon[k] = self.schedules[k].value(len(self.logs[k].scores),
                                                          int(self.steps[k]))  # fmt: skip
            rng = self.rngs[k]
            if rng.random() < self.epsilon[k]:
                actions[k] = rng.integers(self.n_actions)
        return actions

    def record_losses(self, due: np.ndarray, values: np.ndarray) -> None:
        finite = np.isfinite(values)
        self.diverged[due[~finite]] = True
        self.loss_sum[due[finite]] += values[finite]
        self.loss_count[due[finite]] += 1

    def end_episode(self, k: int) -> None:
        count, steps = self.loss_count[k], int(self.steps[k])
        loss = self.loss_sum[k] / count if count else math.nan
        self.logs[k].end_episode(self.episode_return[k], steps, loss)
        self.episode_return[k] = self.loss_sum[k] = self.loss_count[k] = 0
        if not self.linear[k]:
            self.epsilon[k] = self.schedules[k].value(len(self.logs[k].scores), steps)

    def finish(self, agents: np.ndarray) -> None:
        """Take finished agents out: snapshot their results, shrink their groups."""
        for k in agents:
            group = self.groups[self.group_of[k]]
            params, weights = group.snapshot(int(k))
            self.results[k] = self.logs[k].result(int(self.steps[k]), str(self.stop_reason[k]),
                                                  self.start, GreedyQPolicy(group.net, params),
                                                  weights)  # fmt: skip
            self.active[k] = False
            self.envs[k].close()
        for g, group in enumerate(self.groups):
            leaving = agents[self.group_of[agents] == g]
            if leaving.size:
                group.drop(leaving)
        if self.on_finish is not None:
            for k in agents:
                self.on_finish(int(k), self.results[k])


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
        return q_target_next.max(-1)
    chosen = q_online_next.argmax(-1)[..., None]
    return np.take_along_axis(q_target_next, chosen, -1)[..., 0]


def td_loss(
    q: np.ndarray, target: np.ndarray, huber: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Mean TD loss per agent over ``[K, B]`` predictions, and its gradient with
    respect to ``q``: squared error, or Huber (smooth L1 with beta 1) for the
    agents where ``huber`` (bool ``[K, 1]``) is set.

    >>> loss, grad = td_loss(np.array([[0.0, 0.0]]), np.array([[0.5, 3.0]]))
    >>> loss.tolist(), grad.tolist()
    ([4.625], [[-0.5, -3.0]])
    """
    error = q - target
    batch = q.shape[-1]
    loss = (error * error).mean(-1)
    grad = error * (2.0 / batch)
    if huber is None:
        return loss, grad
    absolute = np.abs(error)
    smooth = np.where(absolute < 1.0, 0.5 * error * error, absolute - 0.5).mean(-1)
    smooth_grad = np.clip(error, -1.0, 1.0) * (1.0 / batch)
    return np.where(huber[:, 0], smooth, loss), np.where(huber, smooth_grad, grad)


def td_target(
    rewards: np.ndarray, terminated: np.ndarray, next_value: np.ndarray, gamma: np.ndarray
) -> np.ndarray:
    """``r + gamma * (1 - terminated) * V(s')``: no bootstrapping through a true terminal.

    A time-limit truncation is stored with ``terminated = 0``, so it bootstraps.

    >>> td_target(np.array([1.0, 1.0]), np.array([0.0, 1.0]), np.array([10.0, 10.0]), 0.9)
    array([10.,  1.])
    """
    return rewards + gamma * (1.0 - terminated) * next_value

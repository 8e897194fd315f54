"""Online Monte Carlo tree search with heuristic leaf values (Diallo & Chupik).

At every real step a tree is grown from the current state, in a model env
restored from a snapshot of the real one (``agents.lander_state``). Each
simulation descends by UCB,

    a = argmax_a  Q(s, a) + c * sqrt(ln N(s) / N(s, a))         (Diallo & Chupik, eq. 6)

expands one untried action by stepping the model, values the new leaf with
a heuristic instead of a random rollout, and backs the return up the path,

    Q(s, a) <- mean of  r + gamma * V(s')                        (eq. 7)

After the per-action budget (a number of simulations, or milliseconds as
Diallo & Chupik's 40 ms) the root action with the highest Q is played.

Leaf values (``leaf``): ``heuristic_value`` is the largest of Diallo & Chupik's
heuristic action values at the leaf, times ``leaf_scale``, as the paper
describes; ``heuristic_rollout`` is the discounted return of following that
heuristic for ``rollout_steps`` steps in the model (a heuristic rollout).

Differences from Diallo & Chupik: the paper does not say how its tree expanded or
valued leaves beyond "assigned values from the heuristic"; one action is
expanded per simulation here (standard UCT), and the millisecond budget is
optional because it makes results depend on the machine: the default budget
is a fixed number of simulations, which is deterministic.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import gymnasium as gym
import numpy as np

from agents.base import Budget, EnvSpec, Reporter, RunResult
from agents.config import check_range
from agents.heuristics import ValueHeuristicConfig, ValueHeuristicPolicy
from agents.lander_state import LanderSnapshot, restore, snapshot
from agents.rollout import play


@dataclass(frozen=True)
class MCTSConfig:
    """Hyperparameters of heuristic-guided MCTS. Defaults follow Diallo & Chupik where it says."""

    c: float = 600.0
    """UCB exploration constant (Diallo & Chupik: 600)."""
    max_depth: int = 100
    """Deepest level of the tree below the root (Diallo & Chupik: 100)."""
    per_action: Literal["simulations", "ms"] = "simulations"
    """Budget of each decision: a number of simulations (deterministic) or wall time."""
    simulations: int = 50
    """Simulations per action when per_action is simulations."""
    time_ms: float = 40.0
    """Milliseconds per action when per_action is ms (Diallo & Chupik: 40)."""
    gamma: float = 0.99
    """Discount of the backed-up returns."""
    leaf: Literal["heuristic_value", "heuristic_rollout"] = "heuristic_value"
    """How a new leaf is valued (see the module docstring)."""
    leaf_scale: float = 1.0
    """Scale of the heuristic value at a leaf."""
    rollout_steps: int = 20
    """Steps of the heuristic rollout when leaf is heuristic_rollout."""

    def __post_init__(self) -> None:
        check_range("c", self.c, 0.0)
        check_range("gamma", self.gamma, 0.0, 1.0)
        for key in ("max_depth", "simulations", "rollout_steps"):
            check_range(key, getattr(self, key), 1)
        check_range("time_ms", self.time_ms, 0.0, low_open=True)


@dataclass
class Node:
    state: LanderSnapshot
    obs: np.ndarray
    reward: float = 0.0  # reward of the step into this node
    terminal: bool = False
    visits: int = 0
    children: dict[int, Node] = field(default_factory=dict)
    action_visits: dict[int, int] = field(default_factory=dict)
    action_values: dict[int, float] = field(default_factory=dict)


class MCTSPolicy:
    """Plans each action in a model env; needs the real env to read its state."""

    needs_env = True

    def __init__(self, config: MCTSConfig, env: EnvSpec) -> None:
        self.config = config
        self.model = env.make()
        self.model.reset(seed=0)
        self.n_actions = int(self.model.action_space.n)
        self.heuristic = ValueHeuristicPolicy(ValueHeuristicConfig())
        self.simulations_run = 0

    def act(self, observations: np.ndarray) -> np.ndarray:
        raise TypeError("MCTS plans in the environment: call act_env(env, obs)")

    def act_env(self, env: gym.Env, obs: np.ndarray) -> int:
        """The action to play in ``env`` (at observation ``obs``) after a search."""
        root = Node(snapshot(env), np.asarray(obs))
        c = self.config
        deadline = time.perf_counter() + c.time_ms / 1000 if c.per_action == "ms" else None
        done = 0
        while (done < c.simulations) if deadline is None else (time.perf_counter() < deadline):
            self.simulate(root)
            done += 1
        self.simulations_run += done
        return max(root.action_values, key=root.action_values.__getitem__)

    def simulate(self, root: Node) -> None:
        c = self.config
        node, path, depth = root, [], 0
        while True:
            untried = [a for a in range(self.n_actions) if a not in node.children]
            if untried and not node.terminal and depth < c.max_depth:
                action = untried[0]
                child = self.expand(node, action)
                path.append((node, action))
                value = 0.0 if child.terminal else self.leaf_value(child)
                break
            if node.terminal or depth >= c.max_depth:
                value = 0.0 if node.terminal else self.leaf_value(node)
                break
            action = self.select(node)
            path.append((node, action))
            node = node.children[action]
            depth += 1
        for parent, action in reversed(path):
            value = parent.children[action].reward + c.gamma * value
            parent.visits += 1
            count = parent.action_visits.get(action, 0) + 1
            parent.action_visits[action] = count
            mean = parent.action_values.get(action, 0.0)
            parent.action_values[action] = mean + (value - mean) / count

    def select(self, node: Node) -> int:
        log_visits = math.log(max(node.visits, 1))
        return max(
            node.children,
            key=lambda a: (
                node.action_values[a]
                + self.config.c * math.sqrt(log_visits / node.action_visits[a])
            ),
        )

    def expand(self, node: Node, action: int) -> Node:
        restore(self.model, node.state)
        obs, reward, terminated, truncated, _ = self.model.step(action)
        child = Node(snapshot(self.model), obs, float(reward), bool(terminated or truncated))
        node.children[action] = child
        return child

    def leaf_value(self, node: Node) -> float:
        c = self.config
        if c.leaf == "heuristic_value":
            return c.leaf_scale * float(heuristic_values(self.heuristic, node.obs).max())
        restore(self.model, node.state)
        obs, total, discount = node.obs, 0.0, 1.0
        for _ in range(c.rollout_steps):
            action = int(self.heuristic.act(obs[None])[0])
            obs, reward, terminated, truncated, _ = self.model.step(action)
            total += discount * float(reward)
            discount *= c.gamma
            if terminated or truncated:
                break
        return total


def heuristic_values(policy: ValueHeuristicPolicy, obs: np.ndarray) -> np.ndarray:
    """Diallo & Chupik's four action values at one observation."""
    return policy.values(np.asarray(obs)[None])[0]


def load_policy(config: MCTSConfig, weights: None, env: EnvSpec, seed: int) -> MCTSPolicy:
    return MCTSPolicy(config, env)


def train(config: MCTSConfig, env: EnvSpec, seed: int, budget: Budget,
          reporter: Reporter | None = None) -> RunResult:  # fmt: skip
    """Play MCTS for the budget (it plans online; nothing is learned)."""
    policy = MCTSPolicy(config, env)
    return play(policy, env, seed, budget, reporter)

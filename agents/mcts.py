"""Online Monte Carlo tree search with heuristic leaf values (Diallo & Chupik).

At every real step a tree is grown from the current state, in a model env
restored from a snapshot of the real one (``agents.lander_state``). Each
simulation follows Diallo & Chupik's four steps (their figure 2):

1. select: descend from the root by UCB while the nodes are expanded,

       a = argmax_a  Q(s, a) + c * sqrt(ln N(s) / N(s, a))       (Diallo & Chupik, eq. 6)

2. expand the node reached "by every action it can take": step the model once
   from it with each action;
3. assign its Q values from the heuristic: Q(s, a) = r + gamma * V(s'_a), with
   V(s'_a) the heuristic's value of the state each action leads to
   (``node_q: model_step``); or, as the paper's words read literally
   (``node_q: heuristic``), Q(s, a) = V_h(s, a), the heuristic's own action
   values at the node, with no model step per action: a child is stepped into
   only when a later simulation selects its action, and then expanded in turn;
4. back the node's value, max_a Q(s, a), up the path to the root,

       Q(s, a) <- mean of  r + gamma * V(s')                      (eq. 7)

After the per-action budget (a number of simulations, or milliseconds as
Diallo & Chupik's 40 ms) the root action with the highest Q is played.

Leaf values (``leaf``): ``heuristic_value`` is the largest of Diallo & Chupik's
heuristic action values at the leaf, times ``leaf_scale``, as the paper
describes; ``heuristic_rollout`` is the discounted return of following that
heuristic for ``rollout_steps`` steps in the model (a heuristic rollout).

``expand: one`` grows the tree as standard UCT does instead: one untried
action per simulation, its new leaf valued and backed up alone.

Where this differs from Diallo & Chupik, who say no more than the above:
the paper does not give the heuristic's scale against the env's rewards
(``leaf_scale``, 1 here), whether eq. 7's expectation is a mean over visits
(it is here: the model is deterministic given a snapshot, so repeated visits
back up the same leaf values until the subtree below grows), or what its
40 ms bought in simulations on its machine. The millisecond budget is optional
because it makes results depend on the machine and its load: the default
budget is a fixed number of simulations, which is deterministic.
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
from agents.validation import ConfigError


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
    expand: Literal["all", "one"] = "all"
    """Expand a node by every action at once (Diallo & Chupik) or one per simulation (UCT)."""
    node_q: Literal["model_step", "heuristic"] = "model_step"
    """Step 3: an expanded node's Q values from a model step per action and the
    heuristic's value of where it leads, or the heuristic's action values at the
    node itself (the paper's words, literally; ``expand: all`` only)."""

    def __post_init__(self) -> None:
        check_range("c", self.c, 0.0)
        check_range("gamma", self.gamma, 0.0, 1.0)
        for key in ("max_depth", "simulations", "rollout_steps"):
            check_range(key, getattr(self, key), 1)
        check_range("time_ms", self.time_ms, 0.0, low_open=True)
        if self.node_q == "heuristic" and self.expand != "all":
            raise ConfigError("node_q", "heuristic assigns a node's Q values for every action "
                              "at once; it needs expand: all")  # fmt: skip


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
            if node.terminal or depth >= c.max_depth:
                value = 0.0 if node.terminal else self.leaf_value(node)
                break
            if c.node_q == "heuristic":
                if not node.action_values:  # step 3, literally: Q(s, a) = V_h(s, a)
                    value = self.assign_heuristic(node)
                    break
                action = self.select(node)
                path.append((node, action))
                node = node.children.get(action) or self.expand(node, action)
                depth += 1
                continue
            untried = [a for a in range(self.n_actions) if a not in node.children]
            if untried and c.expand == "all":
                value = self.expand_all(node)
                break
            if untried:
                child = self.expand(node, untried[0])
                path.append((node, untried[0]))
                value = 0.0 if child.terminal else self.leaf_value(child)
                break
            action = self.select(node)
            path.append((node, action))
            node = node.children[action]
            depth += 1
        for parent, action in reversed(path):
            value = parent.children[action].reward + c.gamma * value
            self.record(parent, action, value)

    def expand_all(self, node: Node) -> float:
        """Expand ``node`` by every action, each valued by the heuristic; its value."""
        for action in range(self.n_actions):
            child = self.expand(node, action)
            leaf = 0.0 if child.terminal else self.leaf_value(child)
            self.record(node, action, child.reward + self.config.gamma * leaf)
        return max(node.action_values.values())

    def assign_heuristic(self, node: Node) -> float:
        """Step 3 as the paper words it: every action's Q at ``node`` is the
        heuristic's value of that action there (times ``leaf_scale``), one visit
        each, with no model step; the node's value."""
        values = self.config.leaf_scale * heuristic_values(self.heuristic, node.obs)
        for action in range(self.n_actions):
            self.record(node, action, float(values[action]))
        return max(node.action_values.values())

    @staticmethod
    def record(node: Node, action: int, value: float) -> None:
        """One more backed-up return of ``action`` at ``node``, into its mean."""
        node.visits += 1
        count = node.action_visits.get(action, 0) + 1
        node.action_visits[action] = count
        mean = node.action_values.get(action, 0.0)
        node.action_values[action] = mean + (value - mean) / count

    def select(self, node: Node) -> int:
        """UCB (eq. 6) over the node's valued actions."""
        log_visits = math.log(max(node.visits, 1))
        return max(
            node.action_values,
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

"""The learners. Each agent is one module; this registry names them.

To add an agent: write ``agents/<name>.py`` with a frozen config dataclass and
``train(config, env, seed, budget, reporter) -> RunResult`` (see
``agents.base``), then add one ``AgentSpec`` line below.
"""

from __future__ import annotations

from typing import Any

from agents import dqn, heuristics, linear_sarsa, mcts, random_agent, tabular
from agents.base import (
    AgentSpec,
    Budget,
    EnvNeeds,
    EnvSpec,
    NullReporter,
    Reporter,
    RunResult,
)
from agents.config import build_config
from agents.schema import ConfigError

# The default budget of a DQN run: long enough for Gülsøy's Configuration-3
# to solve LunarLander-v3 (see README, "Budgets").
DQN_BUDGET = Budget(max_steps=600_000)

# Agents that do not learn play a short budget of episodes, then are evaluated.
PLAY_BUDGET = Budget(max_episodes=10)

# The environments each agent can run on (see EnvNeeds): any discrete-action env
# for random actions, a flat observation too for DQN's networks, LunarLander
# itself for the agents that read its state by position or rebuild its world.
ANY_DISCRETE = EnvNeeds()
FLAT_DISCRETE = EnvNeeds(flat_observations=True)
LUNAR_LANDER = EnvNeeds(lunar_lander=True)

AGENTS: dict[str, AgentSpec] = {
    spec.name: spec
    for spec in (
        AgentSpec(
            "dqn",
            dqn.DQNConfig,
            dqn.train,
            "Deep Q-network (Gülsøy, Kancharla, Diallo & Chupik)",
            learner=dqn.DQNLearner,
            default_budget=DQN_BUDGET,
            load_policy=dqn.load_policy,
            needs=FLAT_DISCRETE,
        ),
        AgentSpec(
            "ddqn",
            dqn.DQNConfig,
            dqn.train,
            "Double DQN (Powered Landing, Diallo & Chupik)",
            learner=dqn.DQNLearner,
            defaults={"double": True},
            default_budget=DQN_BUDGET,
            load_policy=dqn.load_policy,
            needs=FLAT_DISCRETE,
        ),
        AgentSpec("random", random_agent.RandomConfig, random_agent.train,
                  "uniform random actions (Slides 2019)", default_budget=PLAY_BUDGET,
                  load_policy=random_agent.load_policy, learns=False,
                  needs=ANY_DISCRETE),
        AgentSpec("heuristic_gym", heuristics.GymHeuristicConfig, heuristics.train_gym,
                  "Gymnasium's hand-written controller (Powered Landing)",
                  default_budget=PLAY_BUDGET,
                  load_policy=heuristics.load_gym, learns=False,
                  needs=LUNAR_LANDER),
        AgentSpec("heuristic_value", heuristics.ValueHeuristicConfig, heuristics.train_value,
                  "value-function heuristic (Diallo & Chupik)", default_budget=PLAY_BUDGET,
                  load_policy=heuristics.load_value, learns=False,
                  needs=LUNAR_LANDER),
        AgentSpec("sarsa_tabular", tabular.TabularConfig, tabular.train_sarsa,
                  "SARSA on a binned state (Slides 2019)",
                  default_budget=Budget(max_episodes=20_000), load_policy=tabular.load_policy,
                  needs=LUNAR_LANDER),
        AgentSpec("qlearning_tabular", tabular.TabularConfig, tabular.train_qlearning,
                  "Q-learning on a binned state (Powered Landing, Diallo & Chupik)",
                  default_budget=Budget(max_episodes=20_000), load_policy=tabular.load_policy,
                  needs=LUNAR_LANDER),
        AgentSpec("sarsa_linear", linear_sarsa.LinearSarsaConfig, linear_sarsa.train,
                  "semi-gradient SARSA, linear features (Slides 2019)",
                  default_budget=Budget(max_episodes=10_000),
                  load_policy=linear_sarsa.load_policy, needs=LUNAR_LANDER),
        AgentSpec("mcts", mcts.MCTSConfig, mcts.train,
                  "online tree search, heuristic leaf values (Diallo & Chupik)",
                  default_budget=Budget(max_episodes=1), load_policy=mcts.load_policy,
                  learns=False, needs=LUNAR_LANDER),
    )
}  # fmt: skip


def get_agent(name: str) -> AgentSpec:
    """The registered agent ``name``; ValueError listing the known ones otherwise."""
    try:
        return AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; known agents: {', '.join(AGENTS)}") from None


def make_config(agent: str, values: dict[str, Any]) -> Any:
    """The agent's validated config: its defaults, overridden by ``values``."""
    spec = get_agent(agent)
    return build_config(spec.config_type, {**spec.defaults, **values})


__all__ = [
    "AGENTS",
    "AgentSpec",
    "Budget",
    "ConfigError",
    "EnvNeeds",
    "EnvSpec",
    "NullReporter",
    "Reporter",
    "RunResult",
    "get_agent",
    "make_config",
]

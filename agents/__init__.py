"""The learners. Each agent is one module; this registry names them.

To add an agent here: write ``agents/<name>.py`` with a frozen config dataclass
and ``train(config, env, seed, budget, reporter) -> RunResult`` (see
``agents.base``), then add one ``AgentSpec`` line below. An agent outside this
package needs no line here (``agents.plugins``, docs/EXTENDING.md).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from agents import dqn, heuristics, linear_sarsa, mcts, plugins, random_agent, tabular
from agents.base import (
    AGENT_CONTRACT,
    AgentSpec,
    Budget,
    EnvNeeds,
    EnvSpec,
    Episode,
    NullReporter,
    Reporter,
    RunResult,
)
from agents.config import build_config
from agents.validation import ConfigError

# The default budget of a DQN run: long enough for Gülsøy's Configuration-3
# to solve LunarLander-v3 (see README, "Budgets"); on the classic-control envs,
# CleanRL's dqn.py budget (total_timesteps 500,000).
DQN_BUDGET = Budget(max_steps=600_000)
CLASSIC_CONTROL_BUDGET = Budget(max_steps=500_000)
DQN_ENV_BUDGETS = {env: CLASSIC_CONTROL_BUDGET for env in ("CartPole-v1", "Acrobot-v1",
                                                           "MountainCar-v0")}  # fmt: skip

# LunarLander-v3 with v2's wind, which carries over between episodes (agents.lunar_wind).
if "LunarLanderCarriedWind-v3" not in gym.registry:
    gym.register(
        "LunarLanderCarriedWind-v3",
        "agents.lunar_wind:CarriedWindLunarLander",
        max_episode_steps=1000,
        reward_threshold=200,
        kwargs={"enable_wind": True},
    )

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
            env_budgets=DQN_ENV_BUDGETS,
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
            env_budgets=DQN_ENV_BUDGETS,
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
    """The agent ``name``: one of this package's, one an installed package registers,
    or ``package.module:NAME`` (``agents.plugins``). ValueError (one line, listing
    the known names) otherwise."""
    if name in AGENTS:
        return AGENTS[name]
    try:
        return plugins.outside_agent(name)
    except plugins.PluginError as error:
        if plugins.is_reference(name):
            raise ValueError(str(error)) from None
        raise ValueError(f"{error}; known agents: {', '.join(known_agents())}, "
                         "or package.module:NAME") from None  # fmt: skip


def known_agents() -> list[str]:
    """This package's agents, then those installed packages register (a registered
    name that is one of this package's is shadowed by it)."""
    return [*AGENTS, *(name for name in plugins.registered() if name not in AGENTS)]


def make_config(agent: str, values: dict[str, Any]) -> Any:
    """The agent's validated config: its defaults, overridden by ``values``."""
    spec = get_agent(agent)
    return build_config(spec.config_type, {**spec.defaults, **values})


__all__ = [
    "AGENTS",
    "AGENT_CONTRACT",
    "AgentSpec",
    "Budget",
    "ConfigError",
    "EnvNeeds",
    "EnvSpec",
    "Episode",
    "NullReporter",
    "Reporter",
    "RunResult",
    "get_agent",
    "known_agents",
    "make_config",
]

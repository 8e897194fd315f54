# expect: agent: unknown agent 'ppo'; known agents: dqn, ddqn, random, heuristic_gym, heuristic_value, sarsa_tabular, qlearning_tabular, sarsa_linear, mcts, or package.module:NAME
agent: ppo
trials: 2
budget: {max_steps: 100}

# expect: agent: expected one of dqn, ddqn, random, heuristic_gym, heuristic_value, sarsa_tabular, qlearning_tabular, sarsa_linear, mcts, got 'ppo'
agent: ppo
trials: 2
budget: {max_steps: 100}

# Every method of the five seed documents at its best-known settings, all
# evaluated on the same 100 episodes, then each re-run over 5 seeds: one
# table puts them side by side (`sweeper report compare_agents`).
description: All agents at their best-known settings, side by side
source: all five source documents
sampler: grid
seed: 5
eval_episodes: 100
agents:
  random:
    budget: {max_episodes: 10}
  heuristic_gym:
    budget: {max_episodes: 10}
  heuristic_value:
    budget: {max_episodes: 10}
  mcts:
    fixed: {simulations: 50}
    budget: {max_episodes: 1}
  sarsa_tabular:
    fixed: {alpha: 0.2, gamma: 0.95}
    budget: {max_episodes: 20000}
  qlearning_tabular:
    fixed: {alpha: 0.2, gamma: 0.95}
    budget: {max_episodes: 20000}
  sarsa_linear:
    fixed: {alpha: 0.1, gamma: 0.9}
    budget: {max_episodes: 10000}
  dqn:
    fixed: {lr: 0.0005, gamma: 0.99, batch_size: 128, hidden_size: 128}
    budget: {max_steps: 600000}
  ddqn:
    fixed: {lr: 0.0001, gamma: 0.999, batch_size: 64, hidden_size: 64, buffer_size: 100000}
    budget: {max_steps: 600000}
leaderboard:
  top: 9
  seeds: 5

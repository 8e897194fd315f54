# Tiny budgets: the whole path (search, re-runs, leaderboard) in well under a
# minute. CI runs it; so can you: `make smoke`.
description: End-to-end check of the sweep path with tiny budgets
source: none (a smoke test)
agent: dqn
env:
  id: LunarLander-v3
sampler: random
trials: 4
seed: 7
budget:
  max_steps: 1500
eval_episodes: 5
fixed:
  buffer_size: 5000
  learning_starts: 256
  hidden_size: 32
params:
  lr: [0.001, 0.0005]
  gamma: [0.99, 0.95]
  batch_size: [32, 64]
leaderboard:
  top: 2
  seeds: 2

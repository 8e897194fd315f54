# A ground-truth pool for measuring how far a sweep's answer can be trusted
# (docs/STATISTICS.md): eight configurations of Gülsøy's search space
# (random_dqn), each trained once in the search and then on 20 fresh seeds at
# the full 600,000-step budget, about 101M env steps in all. They spread
# across the ranking: Gülsøy's Configuration-3, the rest of asha_dqn's top
# five at 09cbd71, the second row of asha_dqn at da7b614, and a mid-table and
# a weak configuration. The fixed settings are random_dqn's.
description: Eight configurations of Gülsøy's space, each on 20 seeds (a pool for docs/STATISTICS.md)
source: Gülsøy
agent: dqn
sampler: grid
seed: 1
budget:
  max_steps: 600000
eval_episodes: 100
fixed:
  epsilon_start: 1.0
  epsilon_decay: 0.995
  epsilon_min: 0.01
  train_every: 4
  layers: 2
  buffer_size: 100000
points:
  - {lr: 0.0005, gamma: 0.99, batch_size: 128, hidden_size: 128}  # Configuration-3
  - {lr: 0.0005, gamma: 0.99, batch_size: 32, hidden_size: 128}
  - {lr: 0.005, gamma: 0.99, batch_size: 128, hidden_size: 32}
  - {lr: 0.005, gamma: 0.99, batch_size: 32, hidden_size: 64}
  - {lr: 0.005, gamma: 0.99, batch_size: 32, hidden_size: 128}
  - {lr: 0.001, gamma: 0.99, batch_size: 128, hidden_size: 64}
  - {lr: 0.0001, gamma: 0.99, batch_size: 64, hidden_size: 64}
  - {lr: 0.001, gamma: 0.85, batch_size: 64, hidden_size: 32}
leaderboard:
  top: 8
  seeds: 20

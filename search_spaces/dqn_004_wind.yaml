# Issue 34: Diallo & Chupik's windy DQN point (Table II's "Values (Wind)":
# buffer 1e5, batch 256, gamma 0.99, lr 1e-7) under today's protocol
# (grid_dqn_wind: the lr reaches Adam, a hard target copy every 1000 env
# steps), wind on v3. One search trial, then 4 fresh seeds: the 5-seed
# interval the one-seed grid point (-309.22) does not give. Its twin under the
# template's protocol is dqn_004_wind_template.
extends: grid_dqn_wind
description: Diallo & Chupik's windy DQN point under today's protocol, 5 seeds
params:
  buffer_size: [100000]
  batch_size: [256]
  gamma: [0.99]
  lr: [1.0e-7]
leaderboard:
  top: 1
  seeds: 4

# Issue 34: Diallo & Chupik's windy Double DQN point (Table III: buffer 1e5,
# batch 64, gamma 0.99, lr 1e-7) under today's protocol (grid_ddqn_wind: the
# lr reaches Adam, Polyak tau 1e-3 every 4 env steps), wind on v3. One search
# trial, then 4 fresh seeds: the 5-seed interval the one-seed grid point
# (-362.00) does not give. Its twin under the template's protocol is
# ddqn_004_wind_template.
extends: grid_ddqn_wind
description: Diallo & Chupik's windy Double DQN point under today's protocol, 5 seeds
params:
  buffer_size: [100000]
  batch_size: [64]
  gamma: [0.99]
  lr: [1.0e-7]
leaderboard:
  top: 1
  seeds: 4

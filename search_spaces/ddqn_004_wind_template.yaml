# Issue 34: Diallo & Chupik's windy Double DQN point (Table III: buffer 1e5,
# batch 64, gamma 0.99, lr 1e-7) under the template's protocol
# (grid_ddqn_wind_template: Adam at 5e-4 whatever lr says, tau 1e-3 every 4
# steps, 2000 episodes), wind on v3. One search trial, then 4 fresh seeds. Its
# twin under today's protocol is ddqn_004_wind.
extends: grid_ddqn_wind_template
description: Diallo & Chupik's windy Double DQN point under the template's protocol, 5 seeds
params:
  buffer_size: [100000]
  batch_size: [64]
  gamma: [0.99]
  lr: [1.0e-7]
leaderboard:
  top: 1
  seeds: 4

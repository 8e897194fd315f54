# Issue 34: Diallo & Chupik's Double DQN point without wind (Table III:
# buffer 1e5, batch 64, gamma 0.999, lr 1e-4) under today's protocol
# (grid_ddqn: the lr reaches Adam, Polyak tau 1e-3 every 4 env steps). One
# search trial, then 4 fresh seeds: the 5-seed interval the one-seed grid point
# (97.66) does not give. Its twin under the template's protocol is
# ddqn_004_template.
extends: grid_ddqn
description: Diallo & Chupik's Double DQN point without wind under today's protocol, 5 seeds
params:
  buffer_size: [100000]
  batch_size: [64]
  gamma: [0.999]
  lr: [1.0e-4]
leaderboard:
  top: 1
  seeds: 4

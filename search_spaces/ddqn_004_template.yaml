# Issue 34: Diallo & Chupik's Double DQN point without wind (Table III:
# buffer 1e5, batch 64, gamma 0.999, lr 1e-4) under the template's protocol
# (grid_ddqn_template: Adam at 5e-4 whatever lr says, tau 1e-3 every 4
# steps, 2000 episodes). One search trial, then 4 fresh seeds. Its twin under
# today's protocol is ddqn_004.
extends: grid_ddqn_template
description: Diallo & Chupik's Double DQN point without wind under the template's protocol, 5 seeds
params:
  buffer_size: [100000]
  batch_size: [64]
  gamma: [0.999]
  lr: [1.0e-4]
leaderboard:
  top: 1
  seeds: 4

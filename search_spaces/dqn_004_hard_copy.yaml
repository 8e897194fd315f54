# Issue 34, item 3: the target network's update at Diallo & Chupik's DQN point
# without wind (buffer 1e5, batch 256, gamma 0.999, lr 1e-4, Table II), the
# only change against dqn_004_soft_update: here grid_dqn's hard copy every 1000
# env steps; there the document's "tau ... set to 0.001" after every learning
# step. Everything else is grid_dqn's protocol (the lr reaches Adam). One
# search trial, then 5 fresh seeds; compare the two with
#   sweeper report dqn_004_soft_update --compare dqn_004_hard_copy
extends: grid_dqn
description: Diallo & Chupik's DQN point without wind, hard target copy every 1000 steps, 6 seeds
params:
  buffer_size: [100000]
  batch_size: [256]
  gamma: [0.999]
  lr: [1.0e-4]
leaderboard:
  top: 1
  seeds: 5

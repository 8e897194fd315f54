# Issue 34, item 3: wind on v3 against v2's carried-over wind, for the learners.
# Diallo & Chupik's windy DQN point (Table II's "Values (Wind)": buffer 1e5,
# batch 256, gamma 0.99, lr 1e-7) under the template's protocol
# (grid_dqn_wind_template: Adam at 5e-4 whatever lr says, tau 1e-3 every 4
# steps), on LunarLander-v3 with wind (drawn afresh at every reset), 5 seeds.
# Its twin dqn_004_carried_wind_template changes the env alone; compare with
#   sweeper report dqn_004_carried_wind_template --compare dqn_004_wind_template
extends: grid_dqn_wind_template
description: Diallo & Chupik's windy DQN point under the template's protocol, wind on v3, 5 seeds
params:
  buffer_size: [100000]
  batch_size: [256]
  gamma: [0.99]
  lr: [1.0e-7]
leaderboard:
  top: 1
  seeds: 4

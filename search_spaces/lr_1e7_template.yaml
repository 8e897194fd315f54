# Issue 34, item 3: can a learning rate of 1e-7 reach 200 in 2000 episodes at
# all? Diallo & Chupik's best windy points (Tables II and III) are at lr 1e-7,
# and they write that every DQN run averaged above 200. This is
# grid_dqn_template's protocol (Polyak tau 1e-3 every learning step, two layers
# of 64, 2000 episodes, epsilon x0.995 an episode) with the learning rate
# reaching Adam (optimizer_lr: null), at their DQN table's two points (buffer
# 1e5, batch 256; gamma 0.99 with wind, 0.999 without), here without wind.
# Both points re-run on 3 more seeds: 4 runs each, the search's and the
# leaderboard's. The greedy mean is the objective; every result.json also
# gives the last and best 100-episode moving averages of training returns.
extends: grid_dqn_template
description: lr 1e-7 applied for 2000 episodes under the template's protocol, at Diallo & Chupik's two DQN points, 4 seeds each
fixed:
  optimizer_lr: null
params:
  buffer_size: [100000]
  batch_size: [256]
  gamma: [0.99, 0.999]
  lr: [1.0e-7]
leaderboard:
  top: 2
  seeds: 3

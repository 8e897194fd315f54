# Kancharla: a grid over the exploration schedule, learning rate and
# discount, 4 x 3 x 4 x 4 = 192 runs of at most 400 episodes, each stopped early
# once the mean of the last 100 episodes exceeds 200 or falls below -700. The
# score is that mean, as in the paper. Network 8-125-100-4, batch 64 from the
# last 100k transitions, epsilon floor 0.01. The target network is copied every
# 1000 env steps (the paper gives no interval).
description: Kancharla's 192-point grid over epsilon, epsilon decay, lr and gamma
source: Kancharla
agent: dqn
sampler: grid
seed: 2
budget:
  max_episodes: 400
  stop_above: 200
  stop_below: -700
  window: 100
objective: train_last100
eval_episodes: 100
fixed:
  hidden_sizes: [125, 100]
  batch_size: 64
  buffer_size: 100000
  epsilon_min: 0.01
  tau: 1.0
  target_update_interval: 1000
params:
  epsilon_start: [1.0, 0.5, 0.3, 0.1]
  epsilon_decay: [0.999, 0.995, 0.900]
  lr: [0.1, 0.01, 0.001, 0.0001]
  gamma: [1.0, 0.5, 0.3, 0.1]
leaderboard:
  top: 5
  seeds: 5

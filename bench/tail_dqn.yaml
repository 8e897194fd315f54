# A fixed-budget sweep small enough to run twice (docs/PERFORMANCE.md, "Idle cores"):
# 64 of Gülsøy's configurations, 100,000 env steps each, no leaderboard.
description: fixed-budget tail measurement (64 trials of 100k steps, Gülsøy's space)
source: Gülsøy
agent: dqn
sampler: random
trials: 64
seed: 7
budget:
  max_steps: 100000
eval_episodes: 20
fixed:
  epsilon_start: 1.0
  epsilon_decay: 0.995
  epsilon_min: 0.01
  train_every: 4
  layers: 2
  buffer_size: 100000
params:
  lr: [0.005, 0.001, 0.0005, 0.0001]
  gamma: [0.99, 0.95, 0.85, 0.80]
  batch_size: [32, 64, 128]
  hidden_size: [32, 64, 128]
leaderboard:
  top: 0

# Optuna TPE over continuous and log-scale ranges of the parameters the seeds
# searched, the exploration schedule and the replay size included. Parallel
# workers use TPE's constant liar, so they do not sample the same point.
description: TPE over DQN's learning rate, discount, sizes, exploration and replay
source: Gülsøy, Kancharla, Diallo & Chupik (their parameters, searched continuously)
agent: dqn
sampler: tpe
trials: 100
seed: 3
budget:
  max_steps: 600000
eval_episodes: 100
params:
  lr: {low: 1.0e-5, high: 5.0e-3, log: true}
  gamma: {low: 0.9, high: 0.999}
  batch_size: [32, 64, 128, 256]
  hidden_size: [32, 64, 128, 256]
  epsilon_start: {low: 0.5, high: 1.0}
  epsilon_decay: {low: 0.98, high: 0.999}
  epsilon_min: {low: 0.001, high: 0.1, log: true}
  buffer_size: {low: 10000, high: 1000000, log: true}
leaderboard:
  top: 5
  seeds: 5

# The sampler benchmark's space (bench/samplers.py): DQN on CartPole-v1 in a
# budget small enough for 15 sweeps to finish in a few hours of both cores, with
# numeric ranges only, so that CMA-ES and QMC (numbers only) search what random,
# TPE and GP search. Around cartpole_dqn's CleanRL defaults: 60,000 env steps a
# trial, stopped once the last 100 training episodes average 475; epsilon from
# 1 to 0.05 over the first 30,000 steps; learning from step 1,000. bench/samplers.py
# sets the sampler and the sweep seed of each sweep.
description: The sampler benchmark's DQN space on CartPole-v1 (60k steps a trial)
agent: dqn
env: CartPole-v1
trials: 24
budget:
  max_steps: 60000
  stop_above: 475
eval_episodes: 20
fixed:
  buffer_size: 10000
  tau: 1.0
  batch_size: 128
  epsilon_schedule: linear
  epsilon_start: 1.0
  epsilon_min: 0.05
  epsilon_decay_steps: 30000
  learning_starts: 1000
  hidden_sizes: [120, 84]
params:
  lr: {low: 0.0001, high: 0.003, log: true}
  gamma: {low: 0.9, high: 0.999}
  train_every: {low: 1, high: 10}
  target_update_interval: {low: 50, high: 1000, log: true}
leaderboard:
  top: 1
  seeds: 5

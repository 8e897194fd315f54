# Gülsøy: random search over four DQN hyperparameters,
# 20 experiments x 20 trials = 400 configurations, then the 15 most promising
# re-run over 5 seeds (the paper's Table I). Trials are labelled the paper's
# way: "exp 13 trial 10".
description: Gülsøy's random search over DQN hyperparameters (Table I)
source: Gülsøy
agent: dqn
sampler: random
experiments: 20
trials_per_experiment: 20
seed: 1
# 600k env steps: enough for the paper's Configuration-3 (lr 5e-4, gamma 0.99,
# batch 128, hidden 128) to solve; see README "Budgets".
budget:
  max_steps: 600000
eval_episodes: 100
# Gülsøy's fixed settings: epsilon 1.0 x0.995 per episode down to 0.01, a
# gradient step every 4 env steps, 2 hidden layers, replay of 100k transitions.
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
  top: 15
  seeds: 5

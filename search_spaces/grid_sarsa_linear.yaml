# Slides 2019's episodic semi-gradient SARSA with linear function approximation
# (best: alpha 0.1, gamma 0.9, exponential epsilon decay, -126.9 over the last
# 100 of 10k episodes), with each feature construction.
description: Linear SARSA over raw, polynomial, RBF and tile-coded features
source: Slides 2019
agent: sarsa_linear
sampler: grid
seed: 0
budget:
  max_episodes: 10000
objective: train_last100
eval_episodes: 100
params:
  features: [raw, polynomial, rbf, tile]
  alpha: [0.1, 0.01]
leaderboard:
  top: 2
  seeds: 3

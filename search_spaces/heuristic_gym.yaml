# Powered Landing's heuristic: Gymnasium's own hand-written controller
# (gymnasium.envs.box2d.lunar_lander.heuristic). Deterministic: the score
# varies only with the episodes it meets; evaluated over 1000 of them.
description: Gymnasium's hand-written LunarLander controller
source: Powered Landing
agent: heuristic_gym
sampler: random
trials: 1
seed: 3
budget:
  max_episodes: 10
eval_episodes: 1000
leaderboard:
  top: 1
  seeds: 5

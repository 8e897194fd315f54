# Slides 2019's baseline: uniform random actions (about -175 over 100 to 10k episodes).
# No hyperparameters: the trials are five seeds of the same agent.
description: Uniform random actions, the baseline every method must beat
source: Slides 2019
agent: random
sampler: random
trials: 5
seed: 0
budget:
  max_episodes: 100
eval_episodes: 100
leaderboard:
  top: 1
  seeds: 5

# The random-search baseline for pbt_dqn (README "Population-based training"):
# random_dqn's first 32 trials, trained to the same 600,000 env steps with no
# exploit or explore. Slot k draws the configuration and seed of random_dqn's
# slot k, which are pbt_dqn's population 0 at its start.
extends: random_dqn
description: random_dqn's first 32 trials (the random-search baseline of pbt_dqn)
experiments: null
trials_per_experiment: null
trials: 32
leaderboard:
  top: 0

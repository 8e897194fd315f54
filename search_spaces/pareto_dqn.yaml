# Issue 36, item 2: a multi-objective search over Gülsøy's DQN space
# (random_dqn's four hyperparameters and fixed settings): the greedy score
# against how fast training gets there, the env steps at which the 100-episode
# moving average of training returns first reaches 200 (LunarLander's solved
# threshold; a trial that never does is worse than any that does). NSGA-II
# breeds each generation of 16 from the front of those before. Pruning works
# as in asha_dqn, on the greedy evaluations at its rungs; a pruned trial is on
# no front. The leaderboard re-runs the front's configurations (the 10 best by
# score, if it has more) over 5 seeds.
extends: asha_dqn
description: Score against env steps to 200 over Gülsøy's DQN space (NSGA-II, successive halving)
sampler: {name: nsga2, population_size: 16}
experiments: 4
trials_per_experiment: 16
seed: 2
objectives:
  eval: maximize
  steps_to_threshold: minimize
leaderboard:
  top: 10
  seeds: 5

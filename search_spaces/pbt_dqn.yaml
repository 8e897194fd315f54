# Population-based training (Jaderberg et al. 2017, "Population Based Training
# of Neural Networks") over Gülsøy's space: 2 populations (one per worker,
# trained as islands) of 32 members, each trained for random_dqn's 600,000 env
# steps. Member k of population p starts from the configuration and seed of
# random_dqn's trial in slot 32p + k, so population 0 is random_dqn's first 32
# trials, trained while they exploit and explore. Every 50,000 env steps (11
# rounds) each member plays the same 10 greedy episodes; within each hidden
# size (it fixes the networks' shape, so it is drawn once and never mutated)
# the bottom quarter each copy a member of the top quarter: networks, Adam's
# moments, epsilon, replay memory and hyperparameters. Each copy then moves lr
# and batch_size to a neighbouring choice, or, one time in four, draws it
# afresh. gamma is drawn once and copied with the networks, never mutated: a
# Q-network estimates returns discounted by its own gamma, so a copy whose
# gamma moved would start from values of another objective (0.99 to 0.95 cuts
# the horizon from about 100 steps to 20). Measured: with gamma mutated, most
# copies of the gamma-0.99 leaders were moved off 0.99 (0.99 is an end of the
# list, so its neighbour is 0.95) and both populations' median members ended
# below zero (README "Population-based training").
extends: random_dqn
description: Population-based training over Gülsøy's space (2 populations of 32, a round every 50,000 env steps)
experiments: null
trials_per_experiment: null
trials: 2
sampler: pbt
pbt:
  population: 32
  interval: 50000
  mutate: [lr, batch_size]
# The leaderboard replays the 5 best members' schedules (their hyperparameters
# round by round, followed back through their copies) from scratch on 5 fresh
# seeds each, with no population around them, so a PBT answer stands beside a
# fixed configuration's of random_dqn on the same footing.
leaderboard:
  top: 5
  seeds: 5

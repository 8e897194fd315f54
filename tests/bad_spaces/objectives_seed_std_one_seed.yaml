# expect: objectives.seed_std: the spread of a trial's seeds needs seeds_per_trial of 2 or more
agent: dqn
sampler: nsga2
trials: 4
budget: {max_steps: 100}
objectives: {eval: maximize, seed_std: minimize}
params:
  lr: [0.001, 0.0001]

# expect: objectives: the cmaes sampler searches one score; expected one of nsga2, tpe, random, grid, qmc with objectives
agent: dqn
sampler: cmaes
trials: 4
budget: {max_steps: 100}
objectives: {eval: maximize, wall_time_s: minimize}
params:
  lr: {low: 0.0001, high: 0.001}

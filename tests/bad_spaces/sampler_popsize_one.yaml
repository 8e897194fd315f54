# expect: sampler.popsize: expected at least 2, got 1
agent: dqn
sampler: {name: cmaes, popsize: 1}
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}

# expect: params.lr: a list of choices, which the cmaes sampler cannot draw (it samples numeric ranges only); give a range (low, high), or use the tpe, gp or random sampler
agent: dqn
sampler: cmaes
trials: 2
budget: {max_steps: 100}
params:
  lr: [0.001, 0.0001]

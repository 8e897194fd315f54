# expect: params.batch_size: a list of choices, which the qmc sampler cannot draw (it samples numeric ranges only); give a range (low, high), or use the tpe, gp or random sampler
agent: dqn
sampler: qmc
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}
  batch_size: [32, 64]

# expect: enqueue: 3 configurations, more than the 2 trials planned
agent: dqn
sampler: tpe
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}
  batch_size: [32, 64]
enqueue: [{lr: 0.0005}, {lr: 0.0002}, {lr: 0.0003}]

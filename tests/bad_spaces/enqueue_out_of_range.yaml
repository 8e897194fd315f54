# expect: enqueue[0].lr: expected a value in its range [0.0001, 0.001], got 0.5
agent: dqn
sampler: tpe
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}
  batch_size: [32, 64]
enqueue: [{lr: 0.5}]

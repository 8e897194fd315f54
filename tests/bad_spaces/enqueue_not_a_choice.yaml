# expect: enqueue[0].batch_size: expected one of its choices [32, 64], got 48
agent: dqn
sampler: tpe
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}
  batch_size: [32, 64]
enqueue: [{batch_size: 48}]

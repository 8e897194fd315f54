# expect: enqueue[1]: the same configuration as enqueue[0]
agent: dqn
sampler: tpe
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}
  batch_size: [32, 64]
enqueue: [{lr: 0.0005, batch_size: 32}, {batch_size: 32, lr: 0.0005}]

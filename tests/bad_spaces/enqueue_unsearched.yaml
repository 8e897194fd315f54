# expect: enqueue[0].hidden_size: not a searched parameter; searched: lr, batch_size
agent: dqn
sampler: tpe
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}
  batch_size: [32, 64]
enqueue: [{hidden_size: 64}]

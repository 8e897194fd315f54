# expect: pbt: missing; sampler: pbt needs its settings (at least interval, in env steps)
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]

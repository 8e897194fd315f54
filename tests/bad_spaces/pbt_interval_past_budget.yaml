# expect: pbt.interval: must be below budget.max_steps (10000), got 10000
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 10000}

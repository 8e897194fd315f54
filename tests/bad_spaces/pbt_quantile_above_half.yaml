# expect: pbt.quantile: expected a number in (0, 0.5], got 0.6
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000, quantile: 0.6}

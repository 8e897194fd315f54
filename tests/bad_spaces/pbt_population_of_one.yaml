# expect: pbt.population: expected at least 2, got 1
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000, population: 1}

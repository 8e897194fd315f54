# expect: pbt: settings of sampler: pbt, but the sampler is random
sampler: random
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000}

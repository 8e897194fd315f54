# expect: pbt.mutate[0]: 'gamma' is not searched; searched: lr, hidden_size
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000, mutate: [gamma]}

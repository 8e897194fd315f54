# expect: params: a pbt sweep needs a searched hyperparameter it may mutate (not one of hidden_size, layers, hidden_sizes, buffer_size; gamma only if named in pbt.mutate)
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  gamma: [0.95, 0.99]
  hidden_size: [32, 64]
pbt: {interval: 1000}

# expect: pruner: a pbt sweep replaces its weak members instead of pruning them; expected none
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000}
pruner: median

# expect: pbt.mutate[1]: hidden_size fixes a member's networks or replay memory, which members copy: it cannot be mutated
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000, mutate: [lr, hidden_size]}

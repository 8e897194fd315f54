# expect: pbt.perturb[1]: expected a positive factor below 1e6, got -1.2
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000, perturb: [0.8, -1.2]}

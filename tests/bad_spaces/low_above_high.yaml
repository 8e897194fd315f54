# expect: params.lr: low (0.1) must not exceed high (0.01)
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.1, high: 0.01}

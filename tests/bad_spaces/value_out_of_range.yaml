# expect: params.gamma: expected a value >= 0.0 and <= 1.0, got 1.5 (with gamma=1.5)
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
params:
  gamma: [0.99, 1.5]

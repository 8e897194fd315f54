# expect: points[1]: sets gamma, lr; every point sets the same as points[0]: lr
agent: dqn
sampler: grid
budget: {max_steps: 100}
points:
  - {lr: 0.001}
  - {lr: 0.0005, gamma: 0.9}

# expect: points[2]: the same configuration as points[0]
agent: dqn
sampler: grid
budget: {max_steps: 100}
points:
  - {lr: 0.001}
  - {lr: 0.0005}
  - {lr: 1e-3}

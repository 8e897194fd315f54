# expect: points[0].lr: also set under fixed
agent: dqn
sampler: grid
budget: {max_steps: 100}
fixed: {lr: 0.001}
points:
  - {lr: 0.001}

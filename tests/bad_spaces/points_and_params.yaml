# expect: params: points lists the configurations; a grid takes params or points, not both
agent: dqn
sampler: grid
budget: {max_steps: 100}
params: {gamma: [0.9, 0.99]}
points:
  - {lr: 0.001}

# expect: points[1].gamma
agent: dqn
sampler: grid
budget: {max_steps: 100}
points:
  - {gamma: 0.9}
  - {gamma: 7}

# expect: points[0].learning_rate
agent: dqn
sampler: grid
budget: {max_steps: 100}
points:
  - {learning_rate: 0.001}

# expect: points[0]: expected
agent: dqn
sampler: grid
budget: {max_steps: 100}
points: [0.001, 0.0005]

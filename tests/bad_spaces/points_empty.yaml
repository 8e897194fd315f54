# expect: points: expected
agent: dqn
sampler: grid
budget: {max_steps: 100}
points: []

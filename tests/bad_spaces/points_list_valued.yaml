# expect: points[0].hidden_sizes: list-valued parameters cannot be searched
agent: dqn
sampler: grid
budget: {max_steps: 100}
points:
  - {hidden_sizes: [64, 64]}

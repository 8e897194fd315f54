# expect: points: a list of configurations for sampler: grid, but the sampler is random
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
points:
  - {lr: 0.001}
  - {lr: 0.0005}

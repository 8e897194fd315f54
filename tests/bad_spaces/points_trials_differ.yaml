# expect: trials: points lists 2 configurations; omit trials or set 2
agent: dqn
sampler: grid
trials: 3
budget: {max_steps: 100}
points:
  - {lr: 0.001}
  - {lr: 0.0005}

# expect: trials: the grid has 4 points; omit trials or set 4
agent: dqn
sampler: grid
trials: 5
budget: {max_steps: 100}
params:
  lr: [0.1, 0.01]
  gamma: [0.9, 0.99]

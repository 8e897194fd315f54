# expect: params.lr: the grid sampler needs a list of choices
agent: dqn
sampler: grid
budget: {max_steps: 100}
params:
  lr: {low: 0.001, high: 0.1}

# expect: params.lr.choices: expected a non-empty list, got list []
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
params:
  lr: []

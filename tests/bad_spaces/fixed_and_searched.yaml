# expect: params.lr: also set under fixed
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
fixed: {lr: 0.001}
params:
  lr: [0.1, 0.01]

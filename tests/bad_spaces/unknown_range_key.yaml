# expect: params.lr.lo: unknown key; expected one of high, log, low, step
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
params:
  lr: {lo: 0.001, high: 0.1}

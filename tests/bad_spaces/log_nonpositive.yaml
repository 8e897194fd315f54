# expect: params.lr.low: a log-scale range needs low > 0, got 0.0
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0, high: 0.1, log: true}

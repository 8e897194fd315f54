# expect: budget: a pbt population trains in lockstep: expected max_steps alone
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000, stop_above: 200}
params:
  lr: [0.001, 0.0005]
pbt: {interval: 1000}

# expect: time_limit: expected a duration above 0 and at most 366 days, got 0 s
agent: dqn
trials: 2
budget: {max_steps: 100}
time_limit: 0m
params:
  lr: [0.001, 0.0001]

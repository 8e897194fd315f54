# expect: time_limit: expected a duration such as 2h, 90m, 1h30m or 45s (or a number of seconds), got '2 hours'
agent: dqn
trials: 2
budget: {max_steps: 100}
time_limit: 2 hours
params:
  lr: [0.001, 0.0001]

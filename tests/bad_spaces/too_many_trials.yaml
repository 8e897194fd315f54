# expect: trials: expected at most 100000, got 1000000000
agent: dqn
trials: 1000000000
budget: {max_steps: 100}

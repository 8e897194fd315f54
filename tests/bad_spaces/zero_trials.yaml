# expect: trials: expected a positive integer, got 0
agent: dqn
trials: 0
budget: {max_steps: 100}

# expect: budget.max_steps: expected a positive integer, got 0
agent: dqn
trials: 2
budget: {max_steps: 0}

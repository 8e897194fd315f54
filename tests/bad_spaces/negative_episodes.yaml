# expect: budget.max_episodes: expected a positive integer, got -5
agent: dqn
trials: 2
budget: {max_episodes: -5}

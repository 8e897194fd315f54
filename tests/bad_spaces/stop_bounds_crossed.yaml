# expect: budget.stop_below: must be below stop_above (200.0), got 300.0
agent: dqn
trials: 2
budget: {max_episodes: 10, stop_above: 200, stop_below: 300}

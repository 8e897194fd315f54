# expect: budget.stop_above: expected a finite number, got 'inf'
agent: dqn
trials: 2
budget: {max_steps: 100, stop_above: "inf"}

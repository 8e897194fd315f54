# expect: fixed.lr: expected a finite number, got nan
agent: dqn
trials: 2
budget: {max_steps: 100}
fixed: {lr: .nan}

# expect: params: keys must be strings, got 1
agent: dqn
trials: 3
budget: {max_steps: 1000}
params:
  1: [0.1, 0.2]

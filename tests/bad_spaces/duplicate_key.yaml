# expect: line 7: duplicate key 'lr' (first on line 6); a key may appear once in a mapping
agent: dqn
trials: 2
budget: {max_steps: 100}
fixed:
  lr: 0.001
  lr: 0.5

# expect: fixed.optimizer_lr: expected a value > 0.0, got -0.0005
agent: dqn
trials: 1
budget: {max_episodes: 1}
fixed: {optimizer_lr: -0.0005}
params:
  lr: [1.0e-4, 1.0e-7]

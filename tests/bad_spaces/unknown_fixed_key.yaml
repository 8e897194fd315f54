# expect: fixed.lrate: unknown hyperparameter of DQNConfig
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
fixed: {lrate: 0.1}

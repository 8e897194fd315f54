# expect: params.learning_rate: unknown hyperparameter of DQNConfig
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
params:
  learning_rate: [0.1, 0.01]

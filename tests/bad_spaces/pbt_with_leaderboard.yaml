# expect: leaderboard.top: a pbt member's hyperparameters change as it trains, so there is no configuration to re-run; expected 0
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000}
leaderboard: {top: 5}

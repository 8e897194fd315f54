# expect: pruner: expected one of none, median, got 'hyperband'
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
pruner: hyperband

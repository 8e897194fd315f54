# expect: sampler: expected one of random, grid, tpe, pbt, got 'bayes'
agent: dqn
sampler: bayes
trials: 2
budget: {max_steps: 100}

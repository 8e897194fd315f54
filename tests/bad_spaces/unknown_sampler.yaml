# expect: sampler.name: expected one of random, grid, tpe, cmaes, gp, qmc, nsga2, pbt, got 'bayes'
agent: dqn
sampler: bayes
trials: 2
budget: {max_steps: 100}

# expect: pruner: the median pruner needs an agent that trains in the population engine (dqn, ddqn); sarsa_tabular trains alone
agent: sarsa_tabular
sampler: random
trials: 2
budget: {max_episodes: 10}
pruner: median

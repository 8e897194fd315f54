# expect: pruner: the median pruner compares trials at env steps; the budget needs max_steps
agent: dqn
sampler: random
trials: 2
budget: {max_episodes: 10}
pruner: {name: median, interval_steps: 100}

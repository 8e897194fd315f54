# expect: pruner.name: expected one of none, median, successive_halving, hyperband, got 'asha'
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
pruner: asha

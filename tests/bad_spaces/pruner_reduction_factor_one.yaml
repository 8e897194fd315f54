# expect: pruner.reduction_factor: expected at least 2, got 1
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 1000}
pruner: {name: successive_halving, min_resource: 100, reduction_factor: 1}

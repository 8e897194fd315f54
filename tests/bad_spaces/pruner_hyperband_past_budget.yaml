# expect: pruner.max_resource: must not exceed budget.max_steps (1000), got 5000
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 1000}
pruner: {name: hyperband, min_resource: 100, max_resource: 5000}

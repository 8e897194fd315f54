# expect: pruner.max_resource: must be above pruner.min_resource (1000), got 500
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 10000}
pruner: {name: hyperband, min_resource: 1000, max_resource: 500}

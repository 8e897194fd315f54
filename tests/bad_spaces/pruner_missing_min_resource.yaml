# expect: pruner.min_resource: missing; the hyperband pruner needs it (in env steps)
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 1000}
pruner: {name: hyperband}

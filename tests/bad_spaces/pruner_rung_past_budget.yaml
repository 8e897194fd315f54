# expect: pruner.min_resource: must be below budget.max_steps (1000), so that trials are evaluated before they end, got 1000
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 1000}
pruner: {name: successive_halving, min_resource: 1000}

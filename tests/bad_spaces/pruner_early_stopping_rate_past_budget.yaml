# expect: pruner.min_early_stopping_rate: its first rung (min_resource x reduction_factor^rate) must be below budget.max_steps (10000), so that trials are evaluated before they end; expected at most 1, got 100
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 10000}
pruner: {name: successive_halving, min_resource: 1000, min_early_stopping_rate: 100}

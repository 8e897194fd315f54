# expect: pruner.bootstrap_count: a rung promotes a trial only once more than bootstrap_count trials have reached it, and the sweep has 3, so every trial would be pruned at its first rung; expected at most 2, got 100000
agent: dqn
sampler: random
trials: 3
budget: {max_steps: 10000}
pruner: {name: successive_halving, min_resource: 1000, bootstrap_count: 100000}

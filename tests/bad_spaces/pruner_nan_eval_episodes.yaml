# expect: pruner.eval_episodes: expected an integer, got nan
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 1000}
pruner: {name: successive_halving, min_resource: 100, eval_episodes: .nan}

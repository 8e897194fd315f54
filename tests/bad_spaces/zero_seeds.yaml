# expect: leaderboard.seeds: expected a positive integer, got 0
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
leaderboard: {top: 3, seeds: 0}

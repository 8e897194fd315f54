# expect: leaderboard.seeds: expected at most 100, got 1000000
agent: dqn
trials: 2
budget: {max_steps: 100}
leaderboard: {top: 5, seeds: 1000000}

# expect: leaderboard.race.max_seeds: expected at most 100, got 1000000000000
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {race: {max_seeds: 1000000000000}}

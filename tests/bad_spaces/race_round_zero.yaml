# expect: leaderboard.race.round: expected a positive integer, got 0
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {race: {max_seeds: 10, round: 0}}

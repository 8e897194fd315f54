# expect: leaderboard.race: expected a mapping
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {race: 20}

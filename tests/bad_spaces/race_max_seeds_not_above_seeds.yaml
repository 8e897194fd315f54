# expect: leaderboard.race.max_seeds: expected more than leaderboard.seeds (5), got 5
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {seeds: 5, race: {max_seeds: 5}}

# expect: leaderboard.race.confidence: expected a finite number, got nan
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {race: {max_seeds: 10, confidence: .nan}}

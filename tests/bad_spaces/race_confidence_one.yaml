# expect: leaderboard.race.confidence: expected a confidence in [0.5, 1), got 1.0
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {race: {max_seeds: 10, confidence: 1.0}}

# expect: leaderboard.race.max_seeds: missing; expected an integer
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {race: {confidence: 0.9}}

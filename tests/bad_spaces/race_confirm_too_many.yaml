# expect: leaderboard.confirm: the ranking's seeds (90) and confirm together must be at most 100, got 150
agent: heuristic_value
sampler: grid
budget: {max_episodes: 1}
params:
  angle_gain: [3.0, 4.0]
leaderboard: {race: {max_seeds: 90}, confirm: 60}

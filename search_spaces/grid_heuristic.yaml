# Diallo & Chupik's value-function heuristic, on a grid around the paper's constants
# (0.15, 0.4, 4, 3, 12, 0.5, 0.15), each point evaluated on the same 100
# episodes; Diallo & Chupik reports 231.56 (SEM 1.69) over 1000 episodes without
# wind for its chosen constants.
description: Grid around Diallo & Chupik's value-function heuristic constants
source: Diallo & Chupik
agent: heuristic_value
sampler: grid
seed: 4
budget:
  max_episodes: 1
eval_episodes: 100
params:
  angle_from_x: [0.1, 0.15, 0.2]
  angle_gain: [3.0, 4.0, 5.0]
  spin_gain: [2.0, 3.0, 4.0]
  descent_offset: [0.4, 0.5, 0.6]
leaderboard:
  top: 5
  seeds: 5

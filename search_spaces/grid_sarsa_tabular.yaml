# Slides 2019's SARSA on a discretised state: 20,000 episodes, gamma 0.95,
# alpha 0.2 and a piecewise-linear epsilon were its final settings; this grid
# puts them beside a smaller step size and a longer horizon.
description: Tabular SARSA on a binned state (Slides 2019's settings and neighbours)
source: Slides 2019
agent: sarsa_tabular
sampler: grid
seed: 0
budget:
  max_episodes: 20000
eval_episodes: 100
params:
  alpha: [0.1, 0.2]
  gamma: [0.95, 0.99]
leaderboard:
  top: 2
  seeds: 3

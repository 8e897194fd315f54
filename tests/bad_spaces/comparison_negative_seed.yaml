# expect: seed: expected a non-negative integer, got -3
agents:
  random: {}
seed: -3
budget: {max_episodes: 2}

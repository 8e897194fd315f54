# expect: eval_episodes: expected a positive integer, got 0 (the eval objective is their mean)
agents:
  random: {}
  heuristic_gym: {}
eval_episodes: 0

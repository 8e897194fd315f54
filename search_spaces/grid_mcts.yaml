# Diallo & Chupik's online MCTS (c = 600, depth 100, heuristic leaf values; 40 ms a
# decision gave 64.2 over 1000 episodes). Each decision here costs a fixed
# number of simulations, so runs are reproducible; MCTS is slow (each
# simulation expands a node by all four actions: about 1.4 ms, so 70 ms per
# decision at 50 simulations on this project's machine), so it is evaluated
# on 20 episodes.
description: Heuristic-guided MCTS over the exploration constant and budget
source: Diallo & Chupik
agent: mcts
sampler: grid
seed: 4
budget:
  max_episodes: 1
eval_episodes: 20
params:
  c: [6.0, 600.0]
  simulations: [20, 50]
  leaf: [heuristic_value, heuristic_rollout]
leaderboard:
  top: 1
  seeds: 3

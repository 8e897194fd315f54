# expect: fixed.node_q: heuristic assigns a node's Q values for every action at once; it needs expand: all
agent: mcts
trials: 1
budget: {max_episodes: 1}
fixed: {node_q: heuristic, expand: one}
params:
  c: [6.0, 600.0]

# expect: fixed.node_q: expected one of model_step, heuristic, got 'rollout'
agent: mcts
trials: 1
budget: {max_episodes: 1}
fixed: {node_q: rollout}
params:
  c: [6.0, 600.0]

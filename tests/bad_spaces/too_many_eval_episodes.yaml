# expect: eval_episodes: expected at most 10000, got 100000000
agent: dqn
trials: 2
budget: {max_steps: 100}
eval_episodes: 100000000

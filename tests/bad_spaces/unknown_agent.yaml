# expect: agent: expected one of dqn, ddqn, got 'ppo'
agent: ppo
trials: 2
budget: {max_steps: 100}

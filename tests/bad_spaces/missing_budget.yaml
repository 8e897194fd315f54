# expect: budget: missing; expected max_steps and/or max_episodes
agent: dqn
trials: 2

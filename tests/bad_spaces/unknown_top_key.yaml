# expect: agnet: unknown key; expected one of
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
agnet: dqn

# expect: trials: missing; the random sampler needs a number of trials
agent: dqn
budget: {max_steps: 100}

# expect: name: expected letters, digits
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
name: ../elsewhere

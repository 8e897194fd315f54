# expect: agent: missing; expected a string
sampler: random
trials: 2
budget: {max_steps: 100}

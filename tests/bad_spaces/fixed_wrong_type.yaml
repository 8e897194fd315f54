# expect: fixed.double: expected true or false, got 'yes please'
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
fixed: {double: yes please}

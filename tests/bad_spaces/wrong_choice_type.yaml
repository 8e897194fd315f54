# expect: params.batch_size.choices[1]: expected an integer, got 'big'
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
params:
  batch_size: [32, big]

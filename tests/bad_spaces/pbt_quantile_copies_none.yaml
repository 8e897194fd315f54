# expect: pbt.population: 2 members at quantile 0.25: floor(2 x 0.25) = 0 of them would ever copy another; expected at least 4 members, or a quantile of at least 1/2
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {interval: 1000, population: 2}

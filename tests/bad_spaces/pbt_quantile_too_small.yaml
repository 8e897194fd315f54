# expect: pbt.quantile: 8 members at quantile 0.1: floor(8 x 0.1) = 0 of them would ever copy another; expected at least 10 members, or a quantile of at least 1/8
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
pbt: {interval: 1000, population: 8, quantile: 0.1}

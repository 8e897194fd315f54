# expect: seeds_per_trial: a pbt population trains each member on one seed and replaces the weak; expected 1
agent: dqn
sampler: pbt
trials: 1
seeds_per_trial: 2
budget: {max_steps: 1000}
pbt: {interval: 500, population: 4}
params:
  lr: {low: 0.0001, high: 0.001, log: true}

# expect: sampler.qmc_type: expected one of sobol, halton, got 'lattice'
agent: dqn
sampler: {name: qmc, qmc_type: lattice}
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}

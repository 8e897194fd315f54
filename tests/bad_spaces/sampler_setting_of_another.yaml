# expect: sampler.popsize: not a setting of the gp sampler; its settings: n_startup_trials, deterministic_objective
agent: dqn
sampler: {name: gp, popsize: 8}
trials: 2
budget: {max_steps: 100}
params:
  lr: {low: 0.0001, high: 0.001, log: true}

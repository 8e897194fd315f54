# expect: pbt.intervals: unknown key; expected one of eval_episodes, interval, mutate, perturb, population, quantile, replay, resample_probability
sampler: pbt
agent: dqn
trials: 1
budget: {max_steps: 10000}
params:
  lr: [0.001, 0.0005]
  hidden_size: [32, 64]
pbt: {intervals: 1000}

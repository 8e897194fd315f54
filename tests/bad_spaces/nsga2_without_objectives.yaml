# expect: sampler: nsga2 searches several objectives; list two or more under objectives
agent: dqn
sampler: nsga2
trials: 4
budget: {max_steps: 100}
params:
  lr: [0.001, 0.0001]

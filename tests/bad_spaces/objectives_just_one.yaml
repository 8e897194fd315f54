# expect: objectives: expected two or more measures, each with maximize or minimize (one is the objective: key), got 1
agent: dqn
sampler: nsga2
trials: 4
budget: {max_steps: 100}
objectives: {eval: maximize}
params:
  lr: [0.001, 0.0001]

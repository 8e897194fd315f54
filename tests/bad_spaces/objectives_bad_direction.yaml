# expect: objectives.eval: expected maximize or minimize, got 'maximise'
agent: dqn
sampler: nsga2
trials: 4
budget: {max_steps: 100}
objectives: {eval: maximise, wall_time_s: minimize}
params:
  lr: [0.001, 0.0001]

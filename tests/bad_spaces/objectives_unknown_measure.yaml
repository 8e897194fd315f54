# expect: objectives.speed: not a measure; expected one of eval, train_last100, train_best100, train_mean, steps_to_threshold, seed_std, wall_time_s
agent: dqn
sampler: nsga2
trials: 4
budget: {max_steps: 100}
objectives: {eval: maximize, speed: minimize}
params:
  lr: [0.001, 0.0001]

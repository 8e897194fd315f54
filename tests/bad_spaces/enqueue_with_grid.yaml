# expect: enqueue: a grid trains its own points (list them under points:); enqueue is for the random, tpe, cmaes, gp and qmc samplers
agent: dqn
sampler: grid
trials: 4
budget: {max_steps: 100}
params:
  lr: [0.0001, 0.001]
  batch_size: [32, 64]
enqueue: [{lr: 0.0005}]

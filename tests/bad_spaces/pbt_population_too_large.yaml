# expect: pbt.population: 100000 members would need up to 2.8 TiB of memory (14.7 MiB a member, twice for its round checkpoints), this machine has
agent: dqn
sampler: pbt
trials: 1
budget: {max_steps: 10000}
fixed: {buffer_size: 200000}
params:
  lr: [0.001, 0.0005]
pbt: {interval: 1000, population: 100000}

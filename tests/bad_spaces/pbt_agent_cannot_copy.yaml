# expect: sampler: pbt needs an agent whose members can copy each other (dqn, ddqn); sarsa_tabular cannot
sampler: pbt
agent: sarsa_tabular
trials: 1
budget: {max_steps: 10000}
params:
  alpha: [0.1, 0.2]
pbt: {interval: 1000}
